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
A fleet of PG-MPC sites in one process: the wall time of one period of all sites.

The fleet rows run the same ``M`` sites twice. First as core controllers, one per site,
stepped in a Python loop; then through ROS with :func:`pgmpc_ros.cli.fleet.run_fleet`: a
plant_sim_node and a pgmpc_node per site in the namespace ``/site_<i>`` (the nodes'
topics are relative names; each site's ``/clock`` is remapped to ``/site_<i>/clock``),
all nodes in one Context and one executor, every plant in lockstep with its controller.
The sites differ in their initial state and in a shift of the tiled price profile
(:func:`site_scenarios`).

A period is one step of every site; its figure is the mean over the run. Memory is the
RSS the sites added (controllers or nodes built and run) divided by ``M``, and for the
core sites also the Python heap they hold (``tracemalloc``). The ROS sites' states are
checked against the core sites' (``ros_bit_equal``): they are the same closed loops.
"""

import time
import tracemalloc
from typing import List, Optional

import numpy as np

from pgmpc_ros.cli.bench.problems import tiled_scenario
from pgmpc_ros.cli.fleet import rss_bytes, run_fleet
from pgmpc_ros.energy.runs import scenario_controller
from pgmpc_ros.energy.scenario import default_scenario, Scenario


def site_scenarios(sites: int, periods: int) -> List[Scenario]:
    """Return the fleet's sites: the default scenario with ``x0`` and prices varied per site."""
    base = default_scenario()
    return [tiled_scenario(periods, base.N, x0=base.x0 * (0.5 + (i % 10) / 10.0),
                           shift=17 * i) for i in range(sites)]


def fleet(sites: int, periods: int, with_ros: bool = True,
          notes: Optional[List[str]] = None) -> dict:
    """
    Dispatch ``sites`` PG-MPC sites for ``periods`` periods: core objects, then ROS sites.

    The core fleet steps one controller per site in a Python loop; the ROS fleet is
    :func:`pgmpc_ros.cli.fleet.run_fleet`: a plant and a pgmpc node per site, each site in
    its own namespace, all in one process and one executor. Both run the same sites, and
    the ROS states are checked against the core's (``ros_bit_equal``).

    Returns
    -------
    dict
        ``sites``, ``periods``; the core's ``period_ms`` (mean wall time of one period of
        all sites), ``per_site_ms``, ``rss_mb_per_site`` (the process's resident memory
        after the run less before it, per site: negative when the allocator gave back
        more than the sites took), ``python_kb_per_site``; and
        ``ros_period_ms``, ``ros_per_site_ms``, ``ros_rss_mb_per_site``, ``ros_setup_s``,
        ``ros_bit_equal``, ``ros_missed`` (or ``ros_skipped``).

    """
    scenarios = site_scenarios(sites, periods)
    rss0 = rss_bytes()
    tracemalloc.start()
    members = [[sc, scenario_controller('pgmpc', sc), [sc.x0.copy()]] for sc in scenarios]
    py_bytes = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    N = scenarios[0].N
    start = time.perf_counter()
    for k in range(periods):
        for scenario, controller, states in members:
            w, x = scenario.w, states[-1]
            decision = controller.step(x, w[k:k + N + 1])
            states.append(scenario.ocp.f(x, decision.u, w[k]))
    period_ms = (time.perf_counter() - start) / periods * 1e3
    rss1 = rss_bytes()
    out = {'sites': sites, 'periods': periods, 'period_ms': period_ms,
           'per_site_ms': period_ms / sites,
           'rss_mb_per_site': (None if rss0 is None or rss1 is None
                               else (rss1 - rss0) / sites / 2 ** 20),
           'python_kb_per_site': py_bytes / sites / 1024.0}
    if not with_ros:
        out['ros_skipped'] = '--no-ros'
        return out
    try:
        ros = run_fleet(scenarios)
    except ImportError as exc:
        out['ros_skipped'] = str(exc).splitlines()[0]
        if notes is not None:
            notes.append(f'ROS fleet skipped: {out["ros_skipped"]}')
        return out
    out.update(ros_period_ms=ros['period_ms'], ros_per_site_ms=ros['per_site_ms'],
               ros_rss_mb_per_site=ros['rss_mb_per_site'], ros_setup_s=ros['setup_s'],
               ros_missed=ros['missed'] + ros['rejected'] + (0 if ros['done'] else 1),
               ros_bit_equal=all(np.array_equal(np.array(member[2]), states)
                                 for member, states in zip(members, ros['states'])))
    if notes is not None and not ros['done']:
        notes.append(f'ROS fleet of {sites} sites did not finish')
    return out
