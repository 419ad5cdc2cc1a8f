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
Replay a recording into a new build of the controller and compare its commands with it.

::

    pgmpc_replay BAG [--params-file YAML] [--rtol R] [--atol A] [--json]

The regression test for field recordings. Each recorded state ``/plant/state`` and its
forecast ``/plant/price_forecast`` (matched by stamp, as ``pgmpc_node`` matches them) is
fed, in stamp order, to the controller built from the ``pgmpc_node`` section of the
params file (default: the package's ``config/pgmpc.yaml``) exactly as ``pgmpc_node``
builds it (:func:`pgmpc_ros.nodes.pgmpc_node.controller_setup`, the values declared and
checked as the node declares them). Its command, through the same ``safe_command`` check,
is compared with the recorded ``/pgmpc/command`` of that step (``numpy.isclose`` with
``--rtol`` and ``--atol``, in kW).

The bag may be written by this package (``bag_recorder_node``, ``pgmpc_demo``) or by
rosbag2 (``ros2 bag record``, MCAP or sqlite3): steps are read from the header stamps, not
from the time a message was logged, and a site's namespaced topics
(``/site_001/plant/state``) are found as well; the params file's sections are matched to
``pgmpc_node`` in that namespace, as rcl matches them.

Exit status: 0 every compared command agrees; 1 a regression (the first differing step and
both commands are printed); 2 bad input (one line on stderr). With ``--json`` the last
stdout line is one JSON object of the results.
"""

from dataclasses import dataclass
import math
import os
from pathlib import Path
import sys
from typing import Dict, List, Optional, Tuple

import numpy as np
from pgmpc_ros import bags, interface
from pgmpc_ros.cli.args import add_json_argument, json_line, make_parser, usage_error
from pgmpc_ros.energy.policies import observe_price

PROG = 'pgmpc_replay'
#: The node whose parameters build the controller.
NODE_NAME = 'pgmpc_node'
#: Default tolerances: the solver's optimum reproduces to ~1e-8 kW on one machine.
DEFAULT_RTOL = 1e-6
DEFAULT_ATOL = 1e-5

Stamp = Tuple[int, int]


class ReplayError(Exception):
    """Bad input for the replay (one line)."""


def default_params_file() -> Path:
    """
    Return the package's ``config/pgmpc.yaml``.

    Looked up in the ament index (a colcon install), then under the Python prefix (a pip
    install puts the data files there), then in the source tree.
    """
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory('pgmpc_ros')))
    except (ImportError, LookupError, OSError, ValueError):
        pass        # no ament index here (AMENT_PREFIX_PATH unset) or not installed in it
    candidates += [Path(sys.prefix) / 'share' / 'pgmpc_ros', Path(__file__).resolve().parents[2]]
    for root in candidates:
        if (root / 'config' / 'pgmpc.yaml').is_file():
            return root / 'config' / 'pgmpc.yaml'
    raise ReplayError("the package's config/pgmpc.yaml is not installed: give --params-file")


def declared_values(overrides: Dict[str, object]) -> Dict[str, object]:
    """
    Declare ``pgmpc_node``'s parameters with ``overrides`` as the node does; return them.

    A throwaway node in a context of its own, with DDS discovery off (nothing reaches the
    network), applies rclpy's own type and range checks: the replay refuses what the node
    refuses (a DOUBLE given as ``1``, a ``tau`` below 0).
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.exceptions import ParameterException
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from pgmpc_ros.nodes.parameters import declare
    from pgmpc_ros.nodes.pgmpc_node import SPECS

    saved = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
    context = Context()
    try:
        rclpy.init(context=context, args=[])
        node = Node('pgmpc_replay', context=context, start_parameter_services=False,
                    parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        try:
            return declare(node, SPECS)
        except ParameterException as exc:
            raise ReplayError(str(exc)) from None
        finally:
            node.destroy_node()
    except (TypeError, ValueError) as exc:     # a value rclpy has no parameter type for
        raise ReplayError(f'bad parameter value: {exc}') from None
    finally:
        context.try_shutdown()
        if saved is None:
            os.environ.pop('ROS_AUTOMATIC_DISCOVERY_RANGE', None)
        else:
            os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = saved


def read_params(path: Path, node_fqn: str) -> Tuple[Dict[str, object], List[str]]:
    """Return the declared values for ``node_fqn`` from a params file and its unknown keys."""
    from pgmpc_ros.nodes import params_file
    from pgmpc_ros.nodes.pgmpc_node import SPECS

    try:
        data = params_file.load(path)
    except params_file.ParamsFileError as exc:
        raise ReplayError(str(exc)) from None
    if not params_file.names_node(data, node_fqn):
        raise ReplayError(f'params file {path} has no section for {node_fqn} (keys: '
                          f'{", ".join(map(str, data))})')
    overrides = params_file.node_parameters(data, node_fqn)
    known = {s.name for s in SPECS}
    unknown = params_file.unknown_keys(overrides, known)
    values = declared_values({k: v for k, v in overrides.items() if k in known})
    return values, unknown


@dataclass(frozen=True)
class Recording:
    """
    The states, forecasts and commands of one site's recording, keyed by stamp.

    ``states`` and ``forecasts`` hold every one of a stamp, in the order recorded: the
    node uses the first valid one, whatever came before it; ``commands`` the first. A
    forecast is kept as its message: its step data depend on the controller's ``demand``
    (:func:`~pgmpc_ros.nodes.conversions.stamped_forecast`).
    """

    namespace: str
    states: Dict[Stamp, List[np.ndarray]]
    forecasts: Dict[Stamp, list]
    commands: Dict[Stamp, np.ndarray]


def _site_namespace(topics) -> str:
    """Return the namespace of the (one) site whose state the bag holds."""
    found = sorted(t for t in topics if t == interface.STATE or t.endswith(interface.STATE))
    if not found:
        raise ReplayError(f'the bag has no {interface.STATE} topic (topics: '
                          f'{", ".join(sorted(topics)) or "none"})')
    if len(found) > 1:
        raise ReplayError(f'the bag holds several sites ({", ".join(found)}): '
                          'replay one site per bag')
    return found[0][:-len(interface.STATE)]


def read_recording(bag) -> Recording:
    """
    Read a bag's states, forecasts and commands by their header stamps (see :class:`Recording`).

    Each is read by name as the node reads it: a message whose names are not the
    interface's is dropped, as the node drops it.
    """
    from pgmpc_ros.nodes.conversions import joint_state, stamped_vector

    try:
        types = bags.bag_topics(bag)
        namespace = _site_namespace(types)
        kinds = (interface.STATE, interface.PRICE_FORECAST, interface.COMMAND)
        topics = {namespace + t: {} for t in kinds}
        names = {namespace + t: interface.VECTOR_NAMES[t] for t in kinds}
        if namespace + interface.COMMAND not in types:
            raise ReplayError(f'the bag has no {namespace + interface.COMMAND} topic: '
                              'nothing to compare with')
        for msg in bags.read_messages(bag):
            if msg.topic in topics:
                try:
                    values = joint_state(msg.data)
                    stamp, vector = stamped_vector(values, names[msg.topic], msg.topic)
                except ValueError:
                    continue            # no JointState, or not its names: the node drops it
                if msg.topic != namespace + interface.PRICE_FORECAST:
                    values = vector
                topics[msg.topic].setdefault(tuple(stamp), []).append(values)
    except bags.BagError as exc:
        raise ReplayError(str(exc)) from None
    states, forecasts, commands = topics.values()
    return Recording(namespace, states, forecasts,
                     {stamp: values[0] for stamp, values in commands.items()})


@dataclass(frozen=True)
class StepResult:
    """One replayed step: its stamp, the recorded and the replayed command (None: none)."""

    step: int
    stamp: Stamp
    recorded: Optional[np.ndarray]
    replayed: Optional[np.ndarray]


def replay(setup, values: dict, recording: Recording) -> Tuple[List[StepResult], int]:
    """
    Feed each matched state and forecast to the controller; return the steps and the skipped.

    Per step as ``PgmpcNode`` does it (``_on_state``, ``_solve``, ``_emit``): the input gate
    (the age is not checked: the recording's times are given), a fresh start after a step
    without a command, ``step``, then the node's command check
    (:meth:`~pgmpc_ros.nodes.pgmpc_node.ControllerSetup.check`). A state without a forecast
    of its stamp is skipped (the node waits for it), as is one the gate refuses or one whose
    demand is not the controller's (``demand``).
    """
    from pgmpc_ros.core.safety import STATE_TOL
    from pgmpc_ros.nodes.conversions import stamped_forecast
    from pgmpc_ros.nodes.input_check import InputGate

    def step_data(forecast):
        try:
            return stamped_forecast(forecast, setup.ocp.n_w > 1)[1]
        except ValueError:
            return None         # a demand other than the controller's: the node drops it

    dt_s = setup.dt_s
    max_age = int(math.floor(values['max_state_age'] / dt_s + 1e-9))
    gate = InputGate(setup.ocp, max_age, max(STATE_TOL, float(values['state_tolerance'])))
    results, skipped, last_step = [], 0, None
    setup.controller.reset()
    for stamp in sorted(recording.states):
        k = interface.step_of_stamp(stamp[0], stamp[1], dt_s)
        x = _first_valid(recording.states[stamp], lambda v: gate.state(v, k, None).ok)
        prices = _first_valid([w for w in map(step_data, recording.forecasts.get(stamp, []))
                               if w is not None], lambda v: gate.forecast(v, k, None).ok)
        if x is None or prices is None:
            skipped += 1
            continue
        w = prices.reshape(-1, setup.ocp.n_w)
        if last_step is not None and k != last_step + 1:
            setup.controller.reset()
        observe_price(setup.policy, w)      # as the node: the guide hears the step's price
        decision = setup.controller.step(x, w)
        last_step = k
        u, report, restart = setup.check(x, decision, w[0])
        if restart:
            setup.controller.reset()
        results.append(StepResult(k, stamp, recording.commands.get(stamp),
                                  u if report.safe else None))
    return results, skipped


def _first_valid(candidates: List[np.ndarray], valid) -> Optional[np.ndarray]:
    """Return the first of ``candidates`` that is ``valid``, None if none is."""
    return next((values for values in candidates if valid(values)), None)


def differs(result: StepResult, rtol: float, atol: float) -> bool:
    """Return whether a step's replayed command differs from the recorded one."""
    if result.recorded is None or result.replayed is None:
        return result.recorded is not result.replayed
    a, b = np.asarray(result.recorded, float), np.asarray(result.replayed, float)
    return a.shape != b.shape or not np.allclose(b, a, rtol=rtol, atol=atol)


def _max_diff(results: List[StepResult]) -> float:
    diffs = [float(np.max(np.abs(np.asarray(r.replayed) - np.asarray(r.recorded))))
             for r in results if r.recorded is not None and r.replayed is not None
             and np.shape(r.recorded) == np.shape(r.replayed)]
    return max(diffs, default=0.0)


def _fmt(u: Optional[np.ndarray]) -> str:
    if u is None:
        return 'none'
    return '[' + ', '.join(f'{v:.6g}' for v in np.asarray(u, float)) + ']'


def build_parser():
    """Return the command-line parser of ``pgmpc_replay``."""
    parser = make_parser(PROG, __doc__, error_type=ReplayError)
    parser.add_argument('bag', help='the recording (a rosbag2 directory, MCAP or sqlite3)')
    parser.add_argument('--params-file', default=None,
                        help='ROS params file with a pgmpc_node section '
                             "(default: the package's config/pgmpc.yaml)")
    parser.add_argument('--rtol', type=float, default=DEFAULT_RTOL,
                        help=f'relative tolerance (default {DEFAULT_RTOL:g})')
    parser.add_argument('--atol', type=float, default=DEFAULT_ATOL,
                        help=f'absolute tolerance in kW (default {DEFAULT_ATOL:g})')
    add_json_argument(parser)
    return parser


def _report(ns, params_file, setup, results, skipped, recording) -> int:
    """Print the outcome (and the JSON line); return the exit status."""
    bad = [r for r in results if differs(r, ns.rtol, ns.atol)]
    first = bad[0] if bad else None
    compared = sum(r.recorded is not None for r in results)
    print(f'{PROG}: {ns.bag}: {len(results)} steps replayed ({setup.name}, '
          f'N={setup.ocp.N}, tau={setup.terminal.tau:g}, rho={setup.terminal.rho:g}; '
          f'params {params_file}); {skipped} recorded states not replayed (no forecast of '
          f'their stamp, or refused by the input checks)')
    if first is None:
        print(f'{PROG}: ok: {compared} recorded commands agree within rtol={ns.rtol:g} '
              f'atol={ns.atol:g} (max |diff| {_max_diff(results):.3g})')
    else:
        print(f'{PROG}: regression at step {first.step} (t = '
              f'{first.stamp[0] + first.stamp[1] * 1e-9:g} s): recorded u = '
              f'{_fmt(first.recorded)}, replayed u = {_fmt(first.replayed)}; '
              f'{len(bad)} of {len(results)} steps differ beyond rtol={ns.rtol:g} '
              f'atol={ns.atol:g}')
    if ns.json:
        print(json_line({
            'bag': str(ns.bag), 'params_file': str(params_file), 'ok': first is None,
            'controller': setup.name, 'steps_replayed': len(results),
            'commands_compared': compared, 'states_skipped': skipped,
            'steps_differing': len(bad), 'rtol': ns.rtol, 'atol': ns.atol,
            'max_abs_diff': _max_diff(results), 'namespace': recording.namespace,
            'first_difference': None if first is None else {
                'step': first.step, 'stamp': list(first.stamp),
                'recorded': first.recorded, 'replayed': first.replayed}}))
    return 0 if first is None else 1


def main(args=None) -> int:
    """Run ``pgmpc_replay``; return the exit status (0 agree, 1 regression, 2 bad input)."""
    from pgmpc_ros.nodes.parameters import NodeConfigError
    from pgmpc_ros.nodes.pgmpc_node import controller_setup

    try:
        ns = build_parser().parse_args(args)
        if not (math.isfinite(ns.rtol) and ns.rtol >= 0 and math.isfinite(ns.atol)
                and ns.atol >= 0):
            raise ReplayError('--rtol and --atol must be finite numbers >= 0')
        recording = read_recording(ns.bag)
        params_file = Path(ns.params_file) if ns.params_file else default_params_file()
        values, unknown = read_params(params_file, f'{recording.namespace}/{NODE_NAME}')
        if unknown:
            print(f'{PROG}: warning: {params_file}: {NODE_NAME} has no parameter '
                  f'{", ".join(unknown)} (ignored)', file=sys.stderr)
        values['policy_source'] = 'inline'    # the guiding policy evaluated here
        setup = controller_setup(values)
        results, skipped = replay(setup, values, recording)
        if not any(r.recorded is not None for r in results):
            raise ReplayError(f'no recorded command matches a replayed step of {ns.bag} '
                              f'({len(results)} steps replayed, {len(recording.commands)} '
                              'commands recorded)')
    except (ReplayError, NodeConfigError) as exc:
        return usage_error(PROG, exc)
    return _report(ns, params_file, setup, results, skipped, recording)


if __name__ == '__main__':
    sys.exit(main())
