# Copyright 2026 pgmpc_ros authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
The ROS interface of the package: topic names, message types and field layouts.

Nothing here imports rclpy, so bag tools and tests can use it without ROS. Only
common_interfaces types are used. Every state, forecast and command is stamped with the
time of its step, ``t(k) = k * dt`` (seconds of sim time, ``dt = 1800 s`` in the
example); ``step_of_stamp`` inverts it.

Layouts (``sensor_msgs/JointState`` is used as a stamped, named float64 vector):

* state ``x(k)``: ``name = ['x1', 'x2']``, ``position = [x1, x2]``;
* price forecast at step ``k``: ``name = []``, ``position = [p(k), ..., p(k+N)]``; with a
  time-varying demand (a price file's ``demand`` column) ``effort = [e(k), ..., e(k+N)]``,
  the energy demanded in each step, else ``effort = []`` (a forecast without demand carries
  the prices only); :func:`forecast_data` reads both as the step data ``w``, and a reader
  planning with the demand (``demand: true``) rejects a forecast without it, and the
  reverse (:class:`DemandMismatch`);
* command ``u(k)``: ``name = ['u1', ..., 'u5']``, ``position = [u1, ..., u5]``;
* centre ``x_f(k)``: like the state;
* plan at step ``k``: ``std_msgs/Float64MultiArray`` with two dims ``rows`` and ``cols``,
  rows ``j = 0..N`` of ``[x1, x2, u1, ..., u5]`` (no input on the last row: NaN);
* policy query: ``name = ['x1', 'x2', 'p']``, ``position = [x1, x2, p]`` (with demand
  ``name = ['x1', 'x2', 'p', 'e']``, :func:`query_names`), stamp = step of the query;
* policy answer: ``name = ['u1', ..., 'u5']``, stamp copied from the query.

Every named vector is read by name (:func:`by_name`, the one reader of names, used by the
nodes and the bag readers): a permutation is mapped, unknown, missing or duplicate names
are rejected with the reason (:class:`NameMismatch`).
"""

from typing import Optional, Sequence, Tuple

import numpy as np

#: Topic names as resolved in the root namespace (and as bags hold them). The nodes create
#: them relative (:func:`node_topic`): in a namespace (``--ros-args -r __ns:=/site_1``)
#: a site's topics are ``/site_1/plant/state`` and so on.
CLOCK = '/clock'
STATE = '/plant/state'
PRICE_FORECAST = '/plant/price_forecast'
COMMAND = '/pgmpc/command'
PLAN = '/pgmpc/plan'
X_F = '/pgmpc/x_f'
DIAGNOSTICS = '/diagnostics'
POLICY_QUERY = '/policy/query'
POLICY_ANSWER = '/policy/answer'
PLANT_COST = '/plant/cost'

#: Message type of each topic, as rosbags and ``ros2 topic`` name it.
TOPIC_TYPES = {
    CLOCK: 'rosgraph_msgs/msg/Clock',
    STATE: 'sensor_msgs/msg/JointState',
    PRICE_FORECAST: 'sensor_msgs/msg/JointState',
    COMMAND: 'sensor_msgs/msg/JointState',
    PLAN: 'std_msgs/msg/Float64MultiArray',
    X_F: 'sensor_msgs/msg/JointState',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
    POLICY_QUERY: 'sensor_msgs/msg/JointState',
    POLICY_ANSWER: 'sensor_msgs/msg/JointState',
    PLANT_COST: 'std_msgs/msg/Float64',
}

#: Topics that stay global in a namespace: ``/clock`` (rclpy's time source subscribes to
#: the absolute name; remap it per site, ``-r /clock:=clock``, for one sim clock per
#: site) and ``/diagnostics`` (the aggregator's input; a status names its node).
GLOBAL_TOPICS = (CLOCK, DIAGNOSTICS)

STATE_NAMES = ['x1', 'x2']
INPUT_NAMES = ['u1', 'u2', 'u3', 'u4', 'u5']
#: The step data ``w(k)``: the price, then (with a time-varying demand) the demand.
STEP_DATA_NAMES = ['p', 'e']
#: A policy query: the state, then the step data (the price).
QUERY_NAMES = STATE_NAMES + ['p']

#: The names of the vector each ``JointState`` topic carries, in the interface's order
#: (the forecast: none, its ``name`` must be empty).
VECTOR_NAMES = {
    STATE: STATE_NAMES,
    PRICE_FORECAST: [],
    COMMAND: INPUT_NAMES,
    X_F: STATE_NAMES,
    POLICY_QUERY: QUERY_NAMES,
    POLICY_ANSWER: INPUT_NAMES,
}


def query_names(n_w: int) -> list:
    """Return the names of a policy query with ``n_w`` numbers of step data (1: ``p``)."""
    return STATE_NAMES + STEP_DATA_NAMES[:n_w]


def node_topic(topic: str) -> str:
    """Return the name a node creates ``topic`` with: relative, but for :data:`GLOBAL_TOPICS`."""
    return topic if topic in GLOBAL_TOPICS else topic.lstrip('/')


def stamp_of_step(k: int, dt_s: float, origin_s: int = 0) -> tuple:
    """
    Return ``(sec, nanosec)`` of step ``k`` for a step length of ``dt_s`` seconds.

    ``origin_s`` is the time of step 0 in whole seconds: 0 for a profile without timestamps,
    the UNIX time of the first step for a market price file (the stamps are then the site's
    real time). Integer nanoseconds: a UNIX time does not fit a double to the nanosecond.
    """
    total_ns = int(origin_s) * 1_000_000_000 + int(round(k * dt_s * 1e9))
    return total_ns // 1_000_000_000, total_ns % 1_000_000_000


def step_of_stamp(sec: int, nanosec: int, dt_s: float, origin_s: int = 0) -> int:
    """Return the step index ``k`` of a stamp (nearest step) for step 0 at ``origin_s``."""
    return int(round(((sec - int(origin_s)) + nanosec * 1e-9) / dt_s))


class NameMismatch(ValueError):
    """
    The names of a received vector are not the interface's (see :func:`by_name`).

    Raised by :func:`pgmpc_ros.nodes.conversions.stamped_vector`, it carries the message's
    ``stamp``.
    """

    stamp: Optional[Tuple[int, int]] = None


def by_name(names: Sequence[str], values: np.ndarray, expected: Sequence[str],
            what: str) -> np.ndarray:
    """
    Return ``values`` in the order of ``expected``, read by their ``names``.

    Parameters
    ----------
    names : sequence of str
        The ``name`` field as received; empty when ``expected`` is (the forecast).
    values : numpy.ndarray
        The ``position`` field as received.
    expected : sequence of str
        The interface's names, in its order.
    what : str
        The vector, for the reason (``state``, ``command``, ...).

    Raises
    ------
    NameMismatch
        With the reason: names where none are expected, a count of names other than of
        values, duplicate, unknown or missing names.

    """
    names = list(names)
    if not expected:
        if names:
            raise NameMismatch(f'{what} has names {names!r}, expected none')
        return values
    if len(names) != values.size:
        raise NameMismatch(f'{what} has {len(names)} names for {values.size} values '
                           f'(names {names!r}, expected {list(expected)!r})')
    duplicate = sorted({n for n in names if names.count(n) > 1})
    unknown = [n for n in names if n not in expected]
    missing = [n for n in expected if n not in names]
    if duplicate or unknown or missing:
        parts = [f'{label} {items!r}' for label, items in (
            ('duplicate', duplicate), ('unknown', unknown), ('missing', missing)) if items]
        raise NameMismatch(f'{what} names {names!r}: {", ".join(parts)} '
                           f'(expected {list(expected)!r})')
    if names == list(expected):
        return values
    return values[[names.index(n) for n in expected]]


class DemandMismatch(ValueError):
    """
    A forecast's demand (``effort``) is not what the reader expects (see :func:`forecast_data`).

    Carries the message's ``stamp`` once the reader sets it.
    """

    stamp: Optional[Tuple[int, int]] = None


def forecast_data(position: np.ndarray, effort: np.ndarray, demand: bool) -> np.ndarray:
    """
    Return a forecast's step data ``w(k..k+N)``, row by row (``n_w = 1``, or 2 with demand).

    Parameters
    ----------
    position : numpy.ndarray
        The prices ``p(k..k+N)``.
    effort : numpy.ndarray
        The demands ``e(k..k+N)``, or empty.
    demand : bool
        Whether the reader plans with the demand (``w = (p, e)``).

    Returns
    -------
    numpy.ndarray
        ``position`` as it is without demand, else ``[p(k), e(k), p(k+1), e(k+1), ...]``
        (the values are not checked here: finiteness and length are the input check's).

    Raises
    ------
    DemandMismatch
        A demand where none is expected or none where one is, or not one demand per price.

    """
    if not demand:
        if effort.size:
            raise DemandMismatch(f'forecast carries {effort.size} demands (effort), but '
                                 'the reader plans without demand (demand: false)')
        return position
    if not effort.size:
        raise DemandMismatch('forecast carries no demand (effort is empty), but the reader '
                             'plans with demand (demand: true)')
    if effort.size != position.size:
        raise DemandMismatch(f'forecast has {effort.size} demands (effort) for '
                             f'{position.size} prices')
    return np.column_stack([position, effort]).reshape(-1)
