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
``pgmpc_demo``: the closed loop through ROS 2, in one process, on sim time.

The plant, policy and controller nodes (and, with ``--bag DIR``, the bag recorder) share
one Context and one executor (:class:`pgmpc_ros.nodes.in_process.InProcessLoop`); the plant
owns ``/clock`` and runs in lockstep, so the run is deterministic and its total equals the
core's ``run(controller, scenario)``. The demo prints the ROS closed-loop cost beside the
core baselines; with ``--json`` the last stdout line has the shape of ``pgmpc_compare
--json``.

With ``--bag DIR`` (a new directory) the run is recorded to ``DIR/<controller>/``; the two
other ROS controllers (of standard MPC, the rule policy and PG-MPC) then run through ROS as
well, each recorded to ``DIR/<name>/``, and the paper's Figure 1 is drawn from the three
bags plus the full-horizon optimum to ``DIR/figure1.png`` (as ``pgmpc_plot DIR -o ...``
would).
``--no-figure`` records the one run only. Progress bars (over the plant's steps, then the
core baselines) go to stderr when it is a terminal; ``--quiet``: none.

Example::

    pgmpc_demo                              # default 24-day scenario, PG-MPC
    pgmpc_demo --steps 96 --bag out/run1 --json   # out/run1/{pgmpc,mpc,policy,figure1.png}
    pgmpc_demo --controller mpc --baselines none

DDS discovery is limited to this host (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) unless
the variable is already set; ``OFF`` keeps every message inside the process. Bad input gives
a one-line error on stderr and exit status 2.
"""

import argparse
from pathlib import Path
import sys
import tempfile
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from pgmpc_ros.cli.args import (add_backend_argument, add_json_argument, add_prices_argument,
                                add_x0_argument, json_line, make_parser, parse_names,
                                scenario_from_args, usage_error)
from pgmpc_ros.cli.compare import summary
from pgmpc_ros.cli.progress import add_quiet_argument, core_runs, progress_bar, step_hook
from pgmpc_ros.core.closed_loop import trajectory_violation
from pgmpc_ros.energy.prices import write_price_series
from pgmpc_ros.energy.scenario import Scenario, ScenarioError

#: Controllers the demo runs through ROS (``policy`` is policy_node in mode control).
ROS_CONTROLLERS = ('pgmpc', 'mpc', 'policy')
#: Core baselines printed beside the ROS run by default.
DEFAULT_BASELINES = ('optimum', 'pgmpc', 'mpc', 'policy')
#: Seconds of sim time per step.
DT_S = 1800.0
#: File name of Figure 1 in the ``--bag`` directory.
FIGURE_NAME = 'figure1.png'


class DemoError(ValueError):
    """Bad demo input; the message is one line meant for the user."""


def model_overrides(scenario: Scenario, with_policy: bool) -> Dict[str, float]:
    """Return the model-number parameters of a scenario's :class:`EnergyParams`."""
    p = scenario.params
    values = {'eta1': p.eta1, 'eta2': p.eta2, 'e_ref': p.e_ref, 'x1_max': p.x1_max,
              'x2_max': p.x2_max, 'u_max': p.u_max}
    if with_policy:
        values.update(p_bar=p.p_bar, u3_bar=p.u3_bar)
    return {k: float(v) for k, v in values.items()}


def guide_parameters(scenario: Scenario) -> Dict[str, object]:
    """Return the guide-policy parameters of a scenario (``p_bar_mode``, ...)."""
    g = scenario.guide
    return {'p_bar_mode': g.mode, 'p_bar_window': int(g.window),
            'p_bar_quantile': float(g.quantile)}


def node_parameters(scenario: Scenario, price_csv, controller: str = 'pgmpc',
                    policy_source: str = 'inline', backend: str = 'production',
                    command_timeout: float = 30.0) -> Tuple[dict, dict, dict]:
    """
    Return the parameters of the plant, policy and pgmpc nodes that run ``scenario``.

    The plant runs in lockstep on sim time and reads its prices (and the demand column of
    a scenario with a demand, which the controllers then plan with: ``demand``) from
    ``price_csv``; see :func:`run_demo` for the other arguments.

    Returns
    -------
    tuple of dict
        ``(plant, policy, pgmpc)`` parameter values by name.

    """
    dt_s = float(scenario.params.dt * 3600.0)
    plant = dict(model_overrides(scenario, False), x0=[float(v) for v in scenario.x0],
                 price_csv=str(price_csv), steps=int(scenario.steps), dt=dt_s,
                 horizon=int(scenario.N) + 1, lockstep=True,
                 command_timeout=float(command_timeout), forecast=scenario.forecast,
                 time_zone=scenario.tz)
    # In mode guide the policy node only answers queries (stamps copied from them): it
    # needs no clock, so it does not subscribe to /clock every step.
    demand = scenario.demand is not None
    policy = dict(model_overrides(scenario, True), **guide_parameters(scenario),
                  demand=demand, use_sim_time=controller == 'policy',
                  mode='control' if controller == 'policy' else 'guide')
    pgmpc = dict(model_overrides(scenario, True), **guide_parameters(scenario),
                 demand=demand, use_sim_time=True,
                 controller=controller if controller != 'policy' else 'pgmpc',
                 policy_source=policy_source, solver_backend=backend,
                 horizon=int(scenario.N), gamma=float(scenario.gamma),
                 tau=float(scenario.terminal.tau), rho=float(scenario.terminal.rho),
                 terminal_slack_penalty=float(scenario.terminal.slack_penalty),
                 control_period=dt_s)
    return plant, policy, pgmpc


def make_recorder(bag_dir, context, label: str, dt_s: float = DT_S, origin_s: int = 0):
    """Return the bag recorder node writing to ``bag_dir`` (the one ``bag_recorder_node`` runs)."""
    from pgmpc_ros.nodes.bag_recorder_node import BagRecorderNode
    return BagRecorderNode(str(bag_dir), dt_s=dt_s, label=label, origin_s=origin_s,
                           context=context)


def run_demo(scenario: Scenario, bag_dir=None, controller: str = 'pgmpc',
             policy_source: str = 'inline', backend: str = 'production',
             discovery: Optional[str] = None, command_timeout: float = 30.0,
             progress: Optional[Callable[[int], None]] = None,
             executor_kind: Optional[str] = None) -> dict:
    """
    Run ``scenario`` in closed loop through the ROS nodes and return the outcome.

    Parameters
    ----------
    scenario : Scenario
        Prices, ``x0``, steps, ``N``, ``gamma``, ``tau``, ``rho`` and model numbers.
    bag_dir : str or pathlib.Path, optional
        Record every topic to this (new) bag directory.
    controller : str
        ``pgmpc`` or ``mpc`` (pgmpc_node) or ``policy`` (policy_node in mode control).
    policy_source : str
        ``inline`` or ``topic`` (pgmpc_node asks policy_node).
    backend : str
        Solver backend of pgmpc_node.
    discovery : str, optional
        ``ROS_AUTOMATIC_DISCOVERY_RANGE`` for this run (None: the environment's, else
        ``LOCALHOST``).
    command_timeout : float
        The plant's lockstep timeout in wall seconds.
    progress : callable, optional
        Called with the step index once the plant has taken each step (e.g.
        :func:`pgmpc_ros.cli.progress.step_hook`).
    executor_kind : str, optional
        The executor of the loop (:data:`pgmpc_ros.nodes.spinning.EXECUTOR_KINDS`; default
        ``$PGMPC_EXECUTOR`` or ``auto``).

    Returns
    -------
    dict
        ``cost``, ``max_violation``, ``solve_ms_p50``, ``wall_s`` (the loop), ``cpu_s``
        (the process's CPU time over the loop), ``setup_s`` (nodes built), ``steps``,
        ``missed``, ``rejected``, ``level_counts``, ``bag_dir`` and the arrays
        ``states``, ``inputs``, ``stage_costs``.

    """
    _check_choices(controller, policy_source)
    from pgmpc_ros.nodes.in_process import InProcessLoop
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix='pgmpc_demo_') as tmp:
        price_csv = Path(tmp) / 'prices.csv'
        # with timestamps: the plant's clock and day-ahead forecasts are the core's
        write_price_series(price_csv, scenario.series)
        values = node_parameters(scenario, price_csv, controller, policy_source, backend,
                                 command_timeout)
        with InProcessLoop(discovery, executor_kind) as loop:
            pgmpc, plant, recorder = _add_nodes(loop, values, controller, policy_source,
                                                bag_dir, int(scenario.series.epoch_s(0)))
            timing = loop.run([plant], on_step=progress)
            if recorder is not None:
                loop.spin_until(lambda: _recorded(recorder, scenario.steps), 5.0, 0.05)
                loop.settle(0.05)
                recorder.close()
            result = plant.result()
            solve_s = np.array(pgmpc.solve_s if pgmpc is not None else [])
            levels = list(pgmpc.level_counts) if pgmpc is not None else []
    return {
        'controller': controller,
        'cost': result.total_cost,
        'max_violation': trajectory_violation(scenario.ocp, result.states, result.inputs,
                                              scenario.w),
        'solve_ms_p50': float(np.median(solve_s) * 1e3) if solve_s.size else None,
        'wall_s': timing.wall_s,
        'cpu_s': timing.cpu_s,
        'setup_s': timing.start - started,
        'steps': int(result.inputs.shape[0]),
        'missed': result.missed,
        'rejected': int(sum(result.rejected.values())),
        'level_counts': levels,
        'bag_dir': None if bag_dir is None else str(bag_dir),
        'states': result.states,
        'inputs': result.inputs,
        'stage_costs': result.stage_costs,
    }


def _check_choices(controller: str, policy_source: str) -> None:
    """Raise DemoError unless the controller and the policy source are known."""
    if controller not in ROS_CONTROLLERS:
        raise DemoError(f'controller must be one of {", ".join(ROS_CONTROLLERS)}, '
                        f'got {controller!r}')
    if policy_source not in ('inline', 'topic'):
        raise DemoError(f"policy source must be 'inline' or 'topic', got {policy_source!r}")


def _add_nodes(loop, values: Tuple[dict, dict, dict], controller: str, policy_source: str,
               bag_dir, origin_s: int = 0) -> tuple:
    """
    Add the demo's nodes to ``loop``; return ``(pgmpc or None, plant, recorder or None)``.

    ``origin_s``: the UNIX time of the plant's step 0 (0 on a profile without timestamps),
    which the recorder counts steps from.
    """
    from pgmpc_ros.nodes.pgmpc_node import PgmpcNode
    from pgmpc_ros.nodes.plant_sim_node import PlantSimNode
    from pgmpc_ros.nodes.policy_node import PolicyNode
    plant_values, policy_values, pgmpc_values = values
    pgmpc = None
    if controller != 'policy':
        pgmpc = loop.node(PgmpcNode, parameters=pgmpc_values)
    # pgmpc_node blocks in its callback until a topic policy answers: the policy node is
    # spun by another thread than the loop's
    loop.node(PolicyNode, parameters=policy_values, background=policy_source == 'topic')
    recorder = None
    if bag_dir is not None:
        recorder = loop.add(make_recorder(bag_dir, loop.context, controller,
                                          plant_values['dt'], origin_s))
    plant = loop.node(PlantSimNode, parameters=plant_values)
    return pgmpc, plant, recorder


def _recorded(recorder, steps: int) -> bool:
    """Return whether the recorder holds every state, command and cost of the run."""
    from pgmpc_ros import interface
    counts = recorder.counts
    return (counts.get(interface.STATE, 0) >= steps + 1
            and counts.get(interface.COMMAND, 0) >= steps
            and counts.get(interface.PLANT_COST, 0) >= steps)


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``pgmpc_demo``."""
    parser = make_parser('pgmpc_demo', __doc__, error_type=DemoError)
    parser.add_argument('--steps', type=int, default=None,
                        help='closed-loop steps (default: 1152 on a profile, the whole '
                             'period of a timestamped file)')
    add_prices_argument(parser)
    add_x0_argument(parser)
    parser.add_argument('--bag', metavar='DIR',
                        help='new directory: one bag per ROS run (DIR/<controller>/) and '
                             f'Figure 1 (DIR/{FIGURE_NAME})')
    parser.add_argument('--no-figure', action='store_true',
                        help='with --bag: record the --controller run only, no Figure 1 '
                             '(skips the other two ROS runs)')
    parser.add_argument('--controller', default='pgmpc', choices=ROS_CONTROLLERS,
                        help='controller run through ROS (default: pgmpc)')
    parser.add_argument('--policy-source', default='inline', choices=('inline', 'topic'),
                        help="pgmpc_node's policy: inline or policy_node over topics")
    add_backend_argument(parser)
    parser.add_argument('--baselines', default=','.join(DEFAULT_BASELINES),
                        help="core runs to print beside, comma list or 'none' "
                             f"(default: {','.join(DEFAULT_BASELINES)})")
    add_json_argument(parser, 'end with one JSON line shaped like pgmpc_compare --json')
    add_quiet_argument(parser)
    return parser


def parse_baselines(text: str) -> Sequence[str]:
    """Parse the comma list of core baselines (``none``: no baseline)."""
    try:
        return parse_names(text, DEFAULT_BASELINES, '--baselines', allow_none=True,
                           allow_empty=True)
    except ScenarioError as exc:
        raise DemoError(str(exc)) from None


def ros_runs(scenario: Scenario, controllers: Sequence[str], bag_root=None,
             policy_source: str = 'inline', backend: str = 'production',
             quiet: bool = False) -> List[dict]:
    """
    Run each controller through ROS (:func:`run_demo`) under one bar over the plant's steps.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    controllers : sequence of str
        Names of :data:`ROS_CONTROLLERS`, run in this order.
    bag_root : str or pathlib.Path, optional
        Record each run to ``bag_root/<controller>/`` (``bag_root`` is created).
    policy_source : str
        ``inline`` or ``topic``.
    backend : str
        Solver backend of pgmpc_node.
    quiet : bool
        No progress bar.

    Returns
    -------
    list of dict
        The outcome of each run (see :func:`run_demo`).

    """
    if bag_root is not None:
        Path(bag_root).mkdir(parents=True)
    results = []
    with progress_bar(len(controllers) * scenario.steps, 'ROS', quiet=quiet) as bar:
        for name in controllers:
            bar.set_postfix_str(name)
            bag_dir = None if bag_root is None else Path(bag_root) / name
            results.append(run_demo(scenario, bag_dir=bag_dir, controller=name,
                                    policy_source=policy_source, backend=backend,
                                    progress=step_hook(bar)))
    return results


def write_figure(bag_root, optimum=None):
    """
    Draw Figure 1 from the bags in ``bag_root`` to ``bag_root/figure1.png``.

    Parameters
    ----------
    bag_root : str or pathlib.Path
        A directory holding one bag per controller (as :func:`ros_runs` writes them).
    optimum : ClosedLoopResult, optional
        The full-horizon optimum when already computed; else it is computed from the bags'
        prices and initial state.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (five panels for the three ROS runs).

    """
    from pgmpc_ros.plotting import figure1_from_bags
    extra = None if optimum is None else {'optimum': optimum}
    return figure1_from_bags([bag_root], Path(bag_root) / FIGURE_NAME, extra_runs=extra)


def format_table(ros: dict, core: Dict[str, dict], more_ros: Sequence[dict] = ()) -> str:
    """Return the table: the ROS run first, then ``more_ros`` (ROS), then the core runs."""
    header = (f'{"controller":<16} {"total cost":>14} {"max violation":>14} '
              f'{"solve p50 [ms]":>15} {"wall [s]":>9}')
    lines = [header, '-' * len(header)]
    rows = [(f'{r["controller"]} (ROS)', r) for r in [ros, *more_ros]]
    rows += [(f'{n} (core)', r) for n, r in core.items()]
    for label, row in rows:
        p50 = row['solve_ms_p50']
        lines.append(f'{label:<16} {row["cost"]:14.6f} {row["max_violation"]:14.2e} '
                     + (f'{p50:15.2f}' if p50 is not None else f'{"-":>15}')
                     + f' {row["wall_s"]:9.2f}')
    return '\n'.join(lines)


def main(args=None) -> int:
    """Run ``pgmpc_demo``; return the exit status."""
    try:
        ns = build_parser().parse_args(args)
        scenario = scenario_from_args(ns)
        baselines = parse_baselines(ns.baselines)
        if ns.bag is not None and Path(ns.bag).exists():
            raise DemoError(f'bag directory already exists: {ns.bag}')
    except (DemoError, ScenarioError) as exc:
        return usage_error('pgmpc_demo', exc)
    figure = ns.bag is not None and not ns.no_figure
    names = [ns.controller] + ([n for n in ROS_CONTROLLERS if n != ns.controller]
                               if figure else [])
    try:
        runs = ros_runs(scenario, names, bag_root=ns.bag, policy_source=ns.policy_source,
                        backend=ns.backend, quiet=ns.quiet)
    except Exception as exc:  # noqa: B902 - a failed run is one line, never a traceback
        return usage_error('pgmpc_demo', exc, status=1)
    ros, more_ros = runs[0], runs[1:]
    core_results = core_runs(baselines, scenario, ns.backend, quiet=ns.quiet, desc='baselines')
    core = {name: summary(res) for name, res in core_results.items()}
    print(format_table(ros, core, more_ros))
    for row in runs:
        if row['missed'] or row['rejected']:
            print(f'warning: {row["controller"]} (ROS): {row["missed"]} missed steps, '
                  f'{row["rejected"]} rejected commands')
    record = {key: ros[key] for key in ('cost', 'max_violation', 'solve_ms_p50', 'wall_s')}
    record.update(source='ros', steps=ros['steps'], missed=ros['missed'],
                  rejected=ros['rejected'])
    if ros['controller'] in core:
        ref = core[ros['controller']]['cost']
        record.update(core_cost=ref, rel_diff=abs(ros['cost'] - ref) / max(abs(ref), 1e-12))
        print(f'ROS vs core {ros["controller"]}: relative difference {record["rel_diff"]:.3e}')
    if ns.bag is not None:
        print('bags: ' + ', '.join(row['bag_dir'] for row in runs))
    if figure:
        try:
            fig = write_figure(ns.bag, core_results.get('optimum'))
        except (OSError, RuntimeError, ValueError) as exc:
            return usage_error('pgmpc_demo', f'figure: {exc}', status=1)
        for ax in fig.axes[1:]:
            print(ax.get_title(loc='left'))
        print(f'figure: {Path(ns.bag) / FIGURE_NAME}')
    if ns.json:
        out = {ros['controller']: record}
        out.update({name: row for name, row in core.items() if name != ros['controller']})
        print(json_line(out))
    return 0


if __name__ == '__main__':
    sys.exit(main())
