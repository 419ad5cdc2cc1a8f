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
The human-readable report of ``pgmpc_bench``: one table per benchmark, then the targets.

:func:`format_report` turns the dict of :func:`pgmpc_ros.cli.bench.suite.run_bench` into
text; ``--json`` prints the same dict as one JSON line after it. Columns: ``p50``,
``p95`` and ``max`` of the timed calls in ms; ``x (a)``: a path's p50 over the production
p50; ``obj diff``: the largest relative difference of a path's optima from the
production solver's; ``cpu p50``: thread CPU time; ``x core``: ROS over core loop; a dash
where a figure was not taken.
"""

from typing import List

import numpy as np

from pgmpc_ros.cli.bench.backends import BACKEND_ROWS
from pgmpc_ros.cli.bench.ros_loop import ROS_VARIANTS
from pgmpc_ros.cli.bench.solve_latency import PATHS


def _fmt(value, spec='.2f') -> str:
    """Return ``value`` formatted, or ``-`` for None and NaN."""
    return '-' if value is None or (isinstance(value, float) and np.isnan(value)) \
        else format(value, spec)


def _latency_lines(lat: dict, ratios: dict) -> List[str]:
    """Return the table of paths (a) to (g)."""
    lines = [f'per-step solve latency, default scenario, N = {lat["N"]}, '
             f'{lat["problems"]} closed-loop problems (PG-MPC total {lat["core_loop_cost"]:.1f}, '
             f'{lat["fallback_steps"]} steps not solved first time)',
             f'(a) and (c) each timed in {lat["passes"]} uninterrupted pass(es) over the '
             "loop's problems, by turns (medians over the passes), (a) replaying the loop's "
             f'solve calls (the same plans: {lat["a_replay_equal"]}; (a) in the loop itself: '
             f'p50 {lat["a_loop_p50_ms"]:.2f} ms)',
             f'{"path":<48} {"p50 [ms]":>9} {"p95 [ms]":>9} {"max [ms]":>9} {"n":>5} '
             f'{"x (a)":>7} {"obj diff":>9} {"cpu p50":>8}']
    lines.append('-' * len(lines[-1]))
    for key, label in PATHS.items():
        row = lat['paths'][key]
        name = f'({key}) {label}'
        if 'skipped' in row:
            lines.append(f'{name:<48} skipped: {row["skipped"]}')
            continue
        ratio = 1.0 if key == 'a' else ratios[key]
        diff = lat['objective_rel_diff_vs_a'].get(key)
        lines.append(f'{name:<48} {row["p50_ms"]:9.2f} {row["p95_ms"]:9.2f} '
                     f'{row["max_ms"]:9.2f} {row["n"]:5d} {ratio:7.2f} {_fmt(diff, ".1e"):>9} '
                     f'{_fmt(row.get("cpu_p50_ms")):>8}')
    g = lat['paths']['g']
    if 'skipped' not in g:
        lines.append(f'(g): {g["solver"]} code generated and compiled in {g["build_s"]:.0f} s; '
                     f'x (a) over its own passes of (a) by turns (p50 {g["a_p50_ms"]:.2f} ms); '
                     f'{g["failed"]} of {g["n"]} solves not optimal')
    return lines


def _backend_lines(side: dict) -> List[str]:
    """Return the table of the HiGHS and Clarabel backends side by side."""
    lines = [f'backends side by side: one PG-MPC closed loop each, default scenario, '
             f'N = {side["N"]}, {side["steps"]} steps (solve call per step; total: the '
             'closed-loop cost)',
             f'{"backend":<58} {"p50 [ms]":>9} {"p95 [ms]":>9} {"cpu p50":>8} '
             f'{"loop [s]":>9} {"total":>12} {"fallbacks":>9}']
    lines.append('-' * len(lines[-1]))
    for name, label in BACKEND_ROWS.items():
        row = side['rows'][name]
        if 'skipped' in row:
            lines.append(f'{label:<58} skipped: {row["skipped"]}')
            continue
        lines.append(f'{label:<58} {row["p50_ms"]:9.3f} {row["p95_ms"]:9.3f} '
                     f'{row["cpu_p50_ms"]:8.3f} {row["loop_wall_s"]:9.2f} '
                     f'{row["total_cost"]:12.3f} {row["fallback_steps"]:9d}')
    if side['highs_over_clarabel_p50'] is not None:
        lines.append(f'HiGHS / Clarabel p50 = {side["highs_over_clarabel_p50"]:.2f}; totals '
                     f'differ by {side["total_rel_diff"]:.1e} (relative)')
    return lines


def _core_and_backtest_lines(core: dict, year: dict) -> List[str]:
    """Return the lines of the full core loop and of the backtest."""
    walls = ' '.join(f'{w:.3f}' for w in core['wall_s'])
    lines = [f'core loop: PG-MPC over the default scenario\'s {core["steps"]} steps '
             f'(closed_loop.simulate): median {core["median_s"]:.3f} s, fastest '
             f'{core["min_s"]:.3f} s, CPU median {core["cpu_median_s"]:.3f} s '
             f'({core["per_step_ms"]:.3f} ms a step; each loop: {walls} s; total '
             f'{core["total_cost"]:.1f})',
             f'Python a step (the loop less the time inside HiGHS run, median): '
             f'{_fmt(core["python_ms"], ".3f")} ms',
             '',
             f'backtest: {year["steps"]} steps ({year["months"]} months) of the default profile '
             f'tiled, N = {year["N"]}, three controllers, the perfect-foresight optimum and '
             f'the monthly figures (energy.backtest.backtest): {year["wall_s"]:.1f} s '
             f'(CPU {year["cpu_s"]:.1f} s)',
             f'{"controller":<12} {"loop [s]":>9} {"cost":>14} {"capture":>8} '
             f'{"max violation":>14}']
    for name, row in year['controllers'].items():
        lines.append(f'{name:<12} {row["wall_s"]:9.2f} {row["cost"]:14.1f} '
                     f'{_fmt(row["capture"], ".3f"):>8} {row["max_violation"]:14.1e}')
    lines.append(f'{"optimum":<12} {year["optimum_s"]:9.2f} {year["optimum_cost"]:14.1f}   '
                 f'(grid only {year["grid_only"]:.1f})')
    return lines


def _horizon_lines(scaling: dict) -> List[str]:
    """Return the table of the per-step cost against ``N`` and the fitted exponents."""
    rounds = scaling.get('rounds', 1)
    lines = [f'per-step cost against N (production, PG-MPC closed loop; best of {rounds} '
             'interleaved round(s), max/min: slowest over fastest round p50)',
             f'{"N":>5} {"p50 [ms]":>9} {"p95 [ms]":>9} {"cpu p50 [ms]":>13} '
             f'{"iterations":>10} {"per iteration [us]":>19} {"max/min":>8}']
    for row in scaling['rows']:
        spread = row.get('rounds_p50_ms') or [row['p50_ms']]
        lines.append(f'{row["N"]:5d} {row["p50_ms"]:9.2f} {row["p95_ms"]:9.2f} '
                     f'{row["cpu_p50_ms"]:13.2f} {_fmt(row.get("iters_p50"), ".1f"):>10} '
                     f'{_fmt(row.get("iter_us_p50"), ".1f"):>19} '
                     f'{max(spread) / min(spread):8.2f}')
    lines.append(f'fitted exponent p50 ~ N^k: k = {_fmt(scaling["exponent"])} (wall), '
                 f'{_fmt(scaling["cpu_exponent"])} (thread CPU time), '
                 f'{_fmt(scaling.get("iteration_exponent"))} (per iteration)')
    return lines


def _warm_start_lines(warm: dict) -> List[str]:
    """Return the tables of the warm start against the cold solve, HiGHS then Clarabel."""
    return (_warm_table(warm['rows'], f'production (HiGHS): the previous basis against a '
                                      f'solve from scratch, each in a pass over the same '
                                      f'{warm["steps"]}-step PG-MPC loop\'s problems; '
                                      'the production path is warm at every N')
            + [''] + _warm_table(warm['clarabel'], f'Clarabel backend (the fallback): warm '
                                                   f'against cold, the same '
                                                   f'{warm["steps"]}-step loop\'s problems '
                                                   f'by turns; warm from N = '
                                                   f'{warm["clarabel_min_n"]} on'))


def _warm_table(rows: List[dict], title: str) -> List[str]:
    """Return one warm-start table under ``title`` (x cold: total time)."""
    lines = [f'warm start against cold, {title}; x cold: total time',
             f'{"N":>5} {"cold iterations":>16} {"warm iterations":>16} {"cold p50 [ms]":>14} '
             f'{"warm p50 [ms]":>14} {"x cold":>7} {"solved again":>18} {"obj diff":>9}']
    for row in rows:
        lines.append(f'{row["N"]:5d} {row["cold_iters_p50"]:16.1f} {row["warm_iters_p50"]:16.1f} '
                     f'{row["cold_p50_ms"]:14.2f} {row["warm_p50_ms"]:14.2f} '
                     f'{row["warm_over_cold"]:7.2f} '
                     f'{row["warm_fallbacks"]:>8d} of {row["warm_solves"]:<6d}'
                     f' {row["objective_rel_diff"]:9.1e}')
    return lines


def _full_horizon_lines(full: dict) -> List[str]:
    """Return the lines of the full-horizon optimum."""
    return [f'full-horizon optimum, {full["steps"]} steps (profile tiled): '
            f'{full["production_s"]:.2f} s (production), cost {full["cost"]:.1f}',
            f'  at {full["ref_steps"]} steps: {full["production_ref_s"]:.2f} s (production) '
            f'against {full["cvxpy_ref_s"]:.2f} s (cvxpy reference); costs '
            f'{full["production_ref_cost"]:.1f} and '
            f'{full["cvxpy_ref_cost"]:.1f}']


def _fleet_lines(fleet: List[dict]) -> List[str]:
    """Return the table of the fleets, core sites then ROS sites."""
    lines = ['fleet: M PG-MPC sites in one process, mean wall time of one period of all '
             'sites; core controllers, then ROS sites (plant + pgmpc node per namespace)',
             f'{"M":>5} {"period [ms]":>12} {"per site [ms]":>14} {"RSS/site [MB]":>14} '
             f'{"py heap/site [kB]":>18} {"ROS period [ms]":>16} {"ROS per site [ms]":>18} '
             f'{"ROS RSS/site [MB]":>18} {"ROS set-up [s]":>15}']
    for row in fleet:
        line = (f'{row["sites"]:5d} {row["period_ms"]:12.1f} {row["per_site_ms"]:14.2f} '
                f'{_fmt(row["rss_mb_per_site"]):>14} {row["python_kb_per_site"]:18.1f}')
        if 'ros_skipped' in row:
            line += f'  ROS skipped: {row["ros_skipped"]}'
        else:
            line += (f' {row["ros_period_ms"]:16.1f} {row["ros_per_site_ms"]:18.2f} '
                     f'{_fmt(row["ros_rss_mb_per_site"]):>18} {row["ros_setup_s"]:15.1f}')
        lines.append(line)
    ros_rows = [row for row in fleet if 'ros_skipped' not in row]
    if ros_rows:
        lines.append('ROS sites equal the core sites bit for bit: '
                     f'{all(row["ros_bit_equal"] for row in ros_rows)}; missed or rejected '
                     f'steps {sum(row["ros_missed"] for row in ros_rows)}')
    return lines


def format_ros(ros: dict) -> List[str]:
    """Return the lines of the ROS lockstep table (``ros_lockstep``'s result)."""
    if 'skipped' in ros:
        return [f'ROS lockstep loop: skipped ({ros["skipped"]})']
    lines = [f'ROS lockstep loop against the core loop, {ros["steps"]} steps, '
             f'{ros["reps"]} repetition(s); x core: median of ROS / core per repetition '
             "(wall time; CPU: the process's CPU time), min: fastest ROS / fastest core run",
             f'{"loop":<48} {"executor":<8} {"wall [s], each repetition":<27} {"x core":>6} '
             f'{"CPU":>5} {"min":>5} {"solve p50 [ms]":>15}']
    lines.append('-' * len(lines[-1]))

    def row(label, executor, walls, ratios, solve_ms):
        text = ' '.join(f'{w:.2f}' for w in walls)
        solve = _fmt(float(np.median(solve_ms)) if solve_ms else None, '.3f')
        lines.append(f'{label:<48} {executor:<8} {text:<27} {ratios[0]:6.2f} '
                     f'{ratios[1]:5.2f} {ratios[2]:5.2f} {solve:>15}')

    row('core (closed_loop.simulate, PG-MPC)', '-', ros['core_wall_s'], (1.0, 1.0, 1.0),
        ros.get('core_solve_ms', []))
    for variant, label in ROS_VARIANTS.items():
        if f'{variant}_wall_s' in ros:
            row(label, ros[f'{variant}_executor'], ros[f'{variant}_wall_s'],
                [ros[f'{variant}_{kind}'] for kind in ('ratio', 'cpu_ratio', 'min_ratio')],
                ros.get(f'{variant}_solve_ms', []))
    lines.append('solve p50: median over the repetitions of the p50 of the solve call inside '
                 'the loop (path (a))')
    core_ms = np.asarray(ros['core_wall_s']) * 1e3 / ros['steps']
    lines.append(f'ROS adds per step: {ros["overhead_ms"]:.3f} ms (median over the repetitions '
                 f'of ROS - core) to a core step of {float(np.median(core_ms)):.3f} ms; '
                 f'fastest runs: {ros["min_overhead_ms"]:.3f} ms to {core_ms.min():.3f} ms')
    lines.append("the floor under it: the loop's 8 messages of a step alone, no logic "
                 f'(bench.ros_floor): {ros["floor_ms"]:.3f} ms a step; ROS / core with '
                 f'nothing but them: {ros["floor_ratio"]:.2f}')
    lines.append("ROS states and inputs equal the core loop's bit for bit: "
                 f'{ros["bit_equal"]}; missed steps {ros["missed"]}, '
                 f'rejected commands {ros["rejected"]}')
    return lines


def _verdict(met) -> str:
    """Return ``met``, ``NOT met`` or ``not checked`` (None)."""
    return 'not checked' if met is None else ('met' if met else 'NOT met')


def _target_lines(t: dict, full: dict) -> List[str]:
    """Return the lines of the targets, one a target."""
    return ['targets:',
            f'  per-step (c)/(a) p50 >= 10 (wall and CPU): {_fmt(t["c_over_a_p50"])} wall, '
            f'{_fmt(t["c_over_a_cpu_p50"])} CPU: {_verdict(t["c_over_a_p50_at_least_10"])}',
            f'  CVXPYgen (g)/(a) p50 >= 3: {_fmt(t["codegen_over_a_p50"])}: '
            f'{_verdict(t["codegen_over_a_p50_at_least_3"])}',
            f'  cost linear in N, exponents <= 1.1: {_fmt(t["horizon_exponent"])} wall, '
            f'{_fmt(t["horizon_cpu_exponent"])} CPU '
            f'({_fmt(t["horizon_iteration_exponent"])} per iteration): '
            f'{_verdict(t["horizon_exponents_at_most_1_1"])}',
            f'  full 1152-step core loop <= 0.6 s: {t["core_loop_s"]:.3f} s '
            f'(CPU {t["core_loop_cpu_s"]:.3f} s): {_verdict(t["core_loop_at_most_0_6"])}',
            f'  17520-step backtest of three controllers <= 60 s: '
            f'{_fmt(t["backtest_s"], ".1f")} s (CPU {_fmt(t["backtest_cpu_s"], ".1f")} s): '
            f'{_verdict(t["backtest_at_most_60"])}',
            f'  ROS loop <= 1.5x the core loop: {_fmt(t["ros_over_core"])} wall, '
            f'{_fmt(t["ros_over_core_cpu"])} CPU, {_fmt(t["ros_over_core_min"])} min: '
            f'{_verdict(t["ros_over_core_at_most_1_5"])}',
            f'  reported: HiGHS / Clarabel p50 {_fmt(t["highs_over_clarabel_p50"])}; full '
            f'horizon {full["steps"]} steps {full["production_s"]:.2f} s']


def format_report(res: dict) -> str:
    """
    Return the human-readable tables of a benchmark result.

    Parameters
    ----------
    res : dict
        The result of :func:`pgmpc_ros.cli.bench.suite.run_bench`.

    Returns
    -------
    str
        The tables, separated by blank lines, then one ``note:`` line per note.

    """
    sections = [_latency_lines(res['latency'], res['ratios']),
                _backend_lines(res['backends']),
                _horizon_lines(res['horizons']),
                _warm_start_lines(res['warm_start']),
                _full_horizon_lines(res['full_horizon']),
                _core_and_backtest_lines(res['core_loop'], res['backtest']),
                _fleet_lines(res['fleet']),
                format_ros(res['ros']),
                _target_lines(res['targets'], res['full_horizon'])]
    lines = sections[0]
    for section in sections[1:]:
        lines += [''] + section
    lines += [f'note: {note}' for note in res['notes']]
    return '\n'.join(lines)
