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
The ROS lockstep loop of ``pgmpc_demo`` timed against the core loop, in one process.

"The ROS loop" is ``pgmpc_demo``'s: plant, policy (mode guide) and pgmpc nodes in one
process and one Context with DDS discovery OFF, timed from the first to the last step
(node set-up excluded); the core loop is ``closed_loop.simulate`` of the same PG-MPC
controller. The ROS closed loop equals the core loop bit for bit, checked on every
repetition (``bit_equal``).

Each repetition runs the core loop and right after it each ROS variant of
:data:`ROS_VARIANTS`: the loop itself (EventsExecutor where rclpy has it), the loop with
the bag recorder (``pgmpc_demo --bag``; the recorder's callbacks take a ``MessageInfo``,
so it runs on SingleThreadedExecutor), the loop on SingleThreadedExecutor without
recorder, and the loop with ``policy_source: topic`` (every ``pi(x)`` PG-MPC evaluates is
a round trip to policy_node). The ratios are medians over the repetitions of ROS wall
time over the core wall time of the same repetition (CPU: the process's CPU time, all
threads), and ``min``: the fastest ROS run over the fastest core run, the figure that
moves least with the machine's drift. ``overhead_ms`` is what the ROS loop adds per step:
unlike the ratio it does not move when the core step gets faster or slower. Beside it,
``floor_ms``: the loop's eight messages of a step alone, without any logic
(:func:`~pgmpc_ros.cli.bench.ros_floor.message_loop`, run after each repetition's ROS
loops), and ``floor_ratio``: the ROS / core ratio a loop that did nothing but those
messages would have, the lowest any node of the package can reach with them.
"""

import tempfile
from typing import Callable, Dict, List

import numpy as np

from pgmpc_ros.cli.bench.problems import tiled_scenario
from pgmpc_ros.cli.bench.ros_floor import message_loop
from pgmpc_ros.cli.bench.stats import median_ratio as _median_ratio, p50_ms as _p50_ms
from pgmpc_ros.core.closed_loop import simulate
from pgmpc_ros.energy.runs import scenario_controller

#: The ROS runs timed against the core loop, each repetition (see :func:`ros_lockstep`).
ROS_VARIANTS = {
    'ros': 'plant + policy + pgmpc nodes (pgmpc_demo)',
    'recorder': 'the same + bag recorder (pgmpc_demo --bag)',
    'single': 'the same, no recorder, SingleThreadedExecutor',
    'topic': 'the same, policy_source: topic',
}

#: The executor each variant asks :class:`~pgmpc_ros.nodes.in_process.InProcessLoop` for
#: (``auto`` gives the recorder, whose callbacks take a ``MessageInfo``, a
#: SingleThreadedExecutor).
VARIANT_EXECUTOR = {'ros': 'auto', 'recorder': 'auto', 'single': 'single', 'topic': 'auto'}


def ros_lockstep(steps: int, reps: int, notes: List[str], recorder: bool = True,
                 single: bool = True, topic: bool = True,
                 tick: Callable[[str], None] = lambda text: None) -> dict:
    """
    Time the ROS lockstep loop of ``pgmpc_demo`` against the core loop, in one process.

    The ROS loop is :func:`pgmpc_ros.cli.demo.run_demo`'s: plant, policy (mode guide) and
    pgmpc nodes in one Context with DDS discovery OFF, spun by the executor of
    :data:`VARIANT_EXECUTOR` (the EventsExecutor where rclpy has it), timed from the
    first to the last step (node set-up excluded). The core loop is
    ``closed_loop.simulate`` of the same PG-MPC controller. Each repetition runs the core
    loop, then the ROS loop, and also (``recorder``) the ROS loop with the bag recorder
    (which needs ``MessageInfo``, so SingleThreadedExecutor), (``single``) the ROS loop
    without recorder on SingleThreadedExecutor and (``topic``) the ROS loop with
    ``policy_source: topic``, pgmpc_node asking policy_node for every ``pi(x)`` (the
    policy node spun by a thread of its own); a short run of each comes first so that no
    loop pays first-call costs. The ratios are medians over the repetitions of
    ``ROS wall / core wall`` of the same repetition (timings drift on a shared machine).

    Parameters
    ----------
    steps : int
        Closed-loop steps (default scenario, N = 48).
    reps : int
        Repetitions.
    notes : list of str
        Gets a line for anything skipped or failed.
    recorder : bool
        Also time the loop with the bag recorder.
    single : bool
        Also time the loop on SingleThreadedExecutor.
    topic : bool
        Also time the loop with the policy asked over topics.
    tick : callable
        Called after each repetition.

    Returns
    -------
    dict
        ``core_wall_s``, ``core_cpu_s`` and, per variant of :data:`ROS_VARIANTS` timed,
        ``<v>_wall_s`` and ``<v>_cpu_s`` (lists over the repetitions; CPU: the process's,
        all threads), ``<v>_ratio`` and ``<v>_cpu_ratio`` (medians), ``<v>_min_ratio``
        (the fastest repetition over the fastest core loop) and ``<v>_executor``;
        ``core_solve_ms`` and ``<v>_solve_ms``: the p50 of the solve call inside the loop,
        per repetition (the same call as path (a)); ``floor_s`` (the loop's messages
        alone, each repetition), ``floor_ms`` (their median per step) and ``floor_ratio``
        (the median of ``(core + floor) / core``);
        ``ratio``, ``cpu_ratio`` and ``min_ratio`` are the ``ros_`` ones; ``overhead_ms``
        and ``min_overhead_ms``: what the ROS loop adds per step, in ms of wall time (the
        median over the repetitions of ROS minus core, and the fastest ROS run minus the
        fastest core run); ``bit_equal`` (the ROS states and inputs equal the core's
        exactly), ``missed`` and ``rejected`` (summed over the ROS runs).

    """
    try:
        from pgmpc_ros.cli.demo import run_demo  # noqa: F401 - rclpy is importable
        from pgmpc_ros.nodes import spinning
    except (ImportError, AttributeError) as exc:
        notes.append(f'ROS lockstep skipped: {exc}'.splitlines()[0])
        return {'skipped': str(exc).splitlines()[0]}
    variants = (['ros'] + (['recorder'] if recorder else []) + (['single'] if single else [])
                + (['topic'] if topic else []))
    try:
        out = _timed_runs(steps, reps, variants, tick)
    except Exception as exc:  # noqa: B902 - a failed ROS run is a note, not a crash
        notes.append(f'ROS lockstep failed: {exc}'.splitlines()[0])
        return {'skipped': f'failed: {exc}'.splitlines()[0]}
    events = 'events' if spinning.events_executor_available() else 'single'
    executors = {'ros': events, 'recorder': 'single', 'single': 'single', 'topic': events}
    _add_ratios(out, executors, variants, steps)
    if not out['bit_equal']:
        notes.append('ROS closed loop differs from the core loop')
    return out


def _core_loop(scenario):
    """Run the core closed loop of PG-MPC on ``scenario``; return its ``SimulationResult``."""
    return simulate(scenario.ocp, scenario_controller('pgmpc', scenario), scenario.x0,
                    scenario.w, scenario.steps)


def _ros_loop(scenario, variant: str, tmp: str, rep) -> dict:
    """Run ``pgmpc_demo``'s loop of one variant of :data:`ROS_VARIANTS`; return its outcome."""
    from pgmpc_ros.cli.demo import run_demo
    bag = f'{tmp}/{variant}{rep}' if variant == 'recorder' else None
    return run_demo(scenario, bag_dir=bag, controller='pgmpc', backend='production',
                    discovery='OFF', policy_source='topic' if variant == 'topic' else 'inline',
                    executor_kind=VARIANT_EXECUTOR[variant])


def _timed_runs(steps: int, reps: int, variants: List[str],
                tick: Callable[[str], None]) -> Dict[str, object]:
    """Run the warm-up and ``reps`` repetitions of the core loop and every variant."""
    scenario = tiled_scenario(steps, 48)
    out = {'steps': steps, 'reps': reps, 'core_wall_s': [], 'core_cpu_s': [],
           'core_solve_ms': [], 'floor_s': [], 'missed': 0, 'rejected': 0, 'bit_equal': True}
    for key in ('wall_s', 'cpu_s', 'solve_ms'):
        out.update({f'{v}_{key}': [] for v in variants})
    with tempfile.TemporaryDirectory(prefix='pgmpc_bench_') as tmp:
        warm = tiled_scenario(min(steps, 24), 48)
        _core_loop(warm)
        for variant in variants:
            _ros_loop(warm, variant, tmp, 'warm')
        message_loop(warm.steps, executor_kind=VARIANT_EXECUTOR['ros'])
        for rep in range(reps):
            core = _core_loop(scenario)
            out['core_wall_s'].append(core.wall_s)
            out['core_cpu_s'].append(core.cpu_s)
            out['core_solve_ms'].append(_p50_ms(core.solve_s))
            for variant in variants:
                ros = _ros_loop(scenario, variant, tmp, rep)
                out[f'{variant}_wall_s'].append(float(ros['wall_s']))
                out[f'{variant}_cpu_s'].append(float(ros['cpu_s']))
                out[f'{variant}_solve_ms'].append(float(ros['solve_ms_p50']))
                out['missed'] += int(ros.get('missed') or 0)
                out['rejected'] += int(ros.get('rejected') or 0)
                out['bit_equal'] = bool(
                    out['bit_equal'] and np.array_equal(ros['states'], core.states)
                    and np.array_equal(ros['inputs'], core.inputs))
            out['floor_s'].append(message_loop(steps, executor_kind=VARIANT_EXECUTOR['ros']))
            tick(f'ROS rep {rep + 1}/{reps}')
    return out


def _add_ratios(out: dict, executors: Dict[str, str], variants: List[str], steps: int) -> None:
    """Add each variant's ratios and executor and the ROS loop's per-step overhead to ``out``."""
    for variant in variants:
        out[f'{variant}_ratio'] = _median_ratio(out[f'{variant}_wall_s'], out['core_wall_s'])
        out[f'{variant}_cpu_ratio'] = _median_ratio(out[f'{variant}_cpu_s'], out['core_cpu_s'])
        out[f'{variant}_min_ratio'] = min(out[f'{variant}_wall_s']) / min(out['core_wall_s'])
        out[f'{variant}_executor'] = executors[variant]
    ros_wall, core_wall = np.asarray(out['ros_wall_s']), np.asarray(out['core_wall_s'])
    out['overhead_ms'] = float(np.median(ros_wall - core_wall)) * 1e3 / steps
    out['min_overhead_ms'] = float(ros_wall.min() - core_wall.min()) * 1e3 / steps
    floor = np.asarray(out['floor_s'])
    out['floor_ms'] = float(np.median(floor)) * 1e3 / steps
    out['floor_ratio'] = float(np.median((core_wall + floor) / core_wall))
    out['ratio'], out['cpu_ratio'] = out['ros_ratio'], out['ros_cpu_ratio']
    out['min_ratio'] = out['ros_min_ratio']
