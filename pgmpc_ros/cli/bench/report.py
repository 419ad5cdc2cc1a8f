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

from pgmpc_ros.cli.bench.ros_loop import ROS_VARIANTS
from pgmpc_ros.cli.bench.solve_latency import PATHS


def _fmt(value, spec='.2f') -> str:
    """Return ``value`` formatted, or ``-`` for None and NaN."""
    return '-' if value is None or (isinstance(value, float) and np.isnan(value)) \
        else format(value, spec)


def _latency_lines(lat: dict, ratios: dict) -> List[str]:
    """Return the table of paths (a) to (f)."""
    lines = [f'per-step solve latency, default scenario, N = {lat["N"]}, '
             f'{lat["problems"]} closed-loop problems (PG-MPC total {lat["core_loop_cost"]:.1f}, '
             f'{lat["fallback_steps"]} steps not solved first time)',
             "(a) and (c) timed by turns on each problem, (a) replaying the loop's solve "
             f'calls (the same plans: {lat["a_replay_equal"]}; (a) in the loop itself: p50 '
             f'{lat["a_loop_p50_ms"]:.2f} ms)',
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
    """Return the table of the warm start against the cold solve."""
    lines = [f'warm start against cold, the same {warm["steps"]}-step PG-MPC loop\'s '
             f'problems (production: warm from N = {warm["min_n"]} on); x cold: total time',
             f'{"N":>5} {"cold iterations":>16} {"warm iterations":>16} {"cold p50 [ms]":>14} '
             f'{"warm p50 [ms]":>14} {"x cold":>7} {"solved again cold":>18} {"obj diff":>9}']
    for row in warm['rows']:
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
            f'against {full["cvxpy_ref_s"]:.2f} s (cvxpy reference, the default of '
            f'full_horizon_optimum); costs {full["production_ref_cost"]:.1f} and '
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
    lines.append("ROS states and inputs equal the core loop's bit for bit: "
                 f'{ros["bit_equal"]}; missed steps {ros["missed"]}, '
                 f'rejected commands {ros["rejected"]}')
    return lines


def _target_lines(t: dict, full: dict) -> List[str]:
    """Return the line of the targets."""
    return [f'targets: (c)/(a) p50 = {_fmt(t["c_over_a_p50"])} wall, '
            f'{_fmt(t["c_over_a_cpu_p50"])} CPU (>= 3: {t["c_over_a_p50_at_least_3"]}); '
            f'exponent = {_fmt(t["horizon_exponent"])} wall, '
            f'{_fmt(t["horizon_cpu_exponent"])} CPU '
            f'(<= 1: {t["horizon_cpu_exponent_at_most_1"]}); '
            f'ROS/core = {_fmt(t["ros_over_core"])} wall, {_fmt(t["ros_over_core_cpu"])} CPU, '
            f'{_fmt(t["ros_over_core_min"])} min '
            f'(<= 1.25: {t["ros_over_core_at_most_1_25"]}); '
            f'full horizon {full["steps"]} steps {full["production_s"]:.2f} s']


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
                _horizon_lines(res['horizons']),
                _warm_start_lines(res['warm_start']),
                _full_horizon_lines(res['full_horizon']),
                _fleet_lines(res['fleet']),
                format_ros(res['ros']),
                _target_lines(res['targets'], res['full_horizon'])]
    lines = sections[0]
    for section in sections[1:]:
        lines += [''] + section
    lines += [f'note: {note}' for note in res['notes']]
    return '\n'.join(lines)
