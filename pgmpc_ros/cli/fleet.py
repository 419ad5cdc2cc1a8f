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
A fleet of sites through ROS 2 in one process: one namespace per site.

Site ``i`` is a plant_sim_node and a pgmpc_node (inline policy) in the namespace
``/site_<i>``, so its topics are ``/site_<i>/plant/state``, ``/site_<i>/pgmpc/command``
and so on (the nodes create them relative, :func:`pgmpc_ros.interface.node_topic`). Each
site keeps its own sim clock: both of its nodes remap ``/clock`` to ``clock``
(``/site_<i>/clock``). All nodes share one Context (DDS discovery OFF) and one executor
(:class:`pgmpc_ros.nodes.in_process.InProcessLoop`); every plant runs in lockstep with its
controller, and the sites interleave as their messages arrive. ``pgmpc_bench`` reports
the wall time per period and the memory per site of this loop.
"""

import os
from pathlib import Path
import tempfile
import time
from typing import Optional, Sequence

import numpy as np

from pgmpc_ros.cli.demo import node_parameters
from pgmpc_ros.energy.prices import write_prices
from pgmpc_ros.energy.scenario import Scenario

#: Node arguments that give a site its own sim clock (``/clock`` -> ``<namespace>/clock``).
SITE_CLOCK_REMAP = ('--ros-args', '-r', '/clock:=clock')


def site_namespace(index: int) -> str:
    """Return the namespace of site ``index`` (``/site_007``)."""
    return f'/site_{index:03d}'


def rss_bytes() -> Optional[int]:
    """Return the resident set size of this process (None where ``/proc`` is missing)."""
    try:
        with open('/proc/self/statm') as handle:
            return int(handle.read().split()[1]) * os.sysconf('SC_PAGE_SIZE')
    except (OSError, ValueError, IndexError):
        return None


def run_fleet(scenarios: Sequence[Scenario], backend: str = 'production',
              command_timeout: float = 60.0, timeout_s: float = 600.0) -> dict:
    """
    Run one site per scenario through ROS in one process until every plant is done.

    Parameters
    ----------
    scenarios : sequence of Scenario
        The sites, all with the same number of steps.
    backend : str
        Solver backend of every pgmpc_node.
    command_timeout : float
        Each plant's lockstep timeout in wall seconds.
    timeout_s : float
        Wall seconds after which the run stops unfinished (``done`` is then False).

    Returns
    -------
    dict
        ``sites``, ``steps``, ``setup_s`` (nodes built), ``wall_s`` (first to last step
        of all sites), ``period_ms`` (``wall_s`` per step: every site advances one
        period), ``per_site_ms``, ``rss_mb_per_site`` (resident memory the sites added,
        nodes built and run; None without ``/proc``), ``done``, ``missed``, ``rejected``,
        ``namespaces``, ``topics`` (the graph's topic names) and per site the
        ``states``, ``inputs`` and ``cost`` of its plant.

    """
    from pgmpc_ros.nodes.in_process import InProcessLoop
    from pgmpc_ros.nodes.pgmpc_node import PgmpcNode
    from pgmpc_ros.nodes.plant_sim_node import PlantSimNode

    steps = {int(sc.steps) for sc in scenarios}
    if len(steps) != 1:
        raise ValueError(f'the sites must have the same number of steps, got {sorted(steps)}')
    namespaces = [site_namespace(i) for i in range(len(scenarios))]
    with tempfile.TemporaryDirectory(prefix='pgmpc_fleet_') as tmp, \
            InProcessLoop(discovery='OFF') as loop:
        rss0 = rss_bytes()
        started = time.perf_counter()
        plants = []
        for namespace, scenario in zip(namespaces, scenarios):
            price_csv = Path(tmp) / f'{namespace.strip("/")}.csv'
            write_prices(price_csv, scenario.prices)
            plant_values, _, pgmpc_values = node_parameters(
                scenario, price_csv, backend=backend, command_timeout=command_timeout)
            site = {'namespace': namespace, 'cli_args': list(SITE_CLOCK_REMAP)}
            loop.node(PgmpcNode, parameters=pgmpc_values, **site)
            plants.append(loop.node(PlantSimNode, parameters=plant_values, **site))
        setup_s = time.perf_counter() - started
        timing = loop.run(plants, timeout_s=timeout_s)
        rss1 = rss_bytes()
        topics = sorted(name for name, _ in plants[0].get_topic_names_and_types())
        runs = [plant.result() for plant in plants]
    count, n_steps = len(scenarios), steps.pop()
    period_ms = timing.wall_s / n_steps * 1e3
    return {
        'sites': count, 'steps': n_steps, 'setup_s': setup_s, 'wall_s': timing.wall_s,
        'period_ms': period_ms, 'per_site_ms': period_ms / count,
        'rss_mb_per_site': (None if rss0 is None or rss1 is None
                            else (rss1 - rss0) / count / 2 ** 20),
        'done': timing.done,
        'missed': sum(run.missed for run in runs),
        'rejected': sum(sum(run.rejected.values()) for run in runs),
        'namespaces': namespaces, 'topics': topics,
        'states': [run.states for run in runs], 'inputs': [run.inputs for run in runs],
        'cost': np.array([run.total_cost for run in runs]),
    }
