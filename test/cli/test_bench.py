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

"""``pgmpc_bench --quick``: every row is there and holds sane numbers (speed is not tested)."""

import importlib.util
import json
import math

import numpy as np
from pgmpc_ros.cli import bench
from pgmpc_ros.cli.bench.stats import fit_exponent, percentiles
import pytest


def positive(value) -> bool:
    """Return whether ``value`` is a finite number > 0."""
    return isinstance(value, (int, float)) and math.isfinite(value) and value > 0


@pytest.fixture(scope='module')
def quick_run():
    """Run the smoke benchmark once for the whole module; return (exit status, stdout)."""
    import contextlib
    import io
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = bench.main(['--quick', '--json'])
    return status, out.getvalue()


def test_quick_run_has_every_row(quick_run):
    status, text = quick_run
    assert status == 0
    lines = text.strip().splitlines()
    res = json.loads(lines[-1])
    report = '\n'.join(lines[:-1])
    for key, label in bench.PATHS.items():
        assert f'({key}) {label}' in report
    assert set(bench.PATHS) == set('abcdefg')
    paths = res['latency']['paths']
    assert set(paths) == set(bench.PATHS)
    for key in ('a', 'b', 'c', 'f'):
        row = paths[key]
        assert all(positive(row[k]) for k in ('p50_ms', 'p95_ms', 'max_ms'))
        assert row['p50_ms'] <= row['p95_ms'] <= row['max_ms']
    assert paths['a']['n'] == res['latency']['steps'] == 48
    # (a) is timed on a replay of the loop's calls: the same plans as in the loop
    assert res['latency']['a_replay_equal'] is True
    assert positive(res['latency']['a_loop_p50_ms'])
    assert res['latency']['fallback_steps'] == 0
    for key in ('d', 'e'):
        assert 'skipped' in paths[key] or positive(paths[key]['p50_ms'])
    # the test extra installs the peers: they run, and on the same problems
    for key, module in (('d', 'casadi'), ('e', 'do_mpc')):
        if importlib.util.find_spec(module) is not None:
            assert positive(paths[key]['p50_ms']), paths[key]
            assert paths[key]['n'] == bench.QUICK['sample']
            assert key in res['latency']['objective_rel_diff_vs_a']
    # Every path solved the same problems as the production path.
    for key, diff in res['latency']['objective_rel_diff_vs_a'].items():
        assert diff <= 1e-5, key
    # (f) is the bare solve inside (c): it cannot take longer than the call around it.
    assert paths['f']['p50_ms'] <= paths['c']['p50_ms']
    assert all(positive(v) for v in res['ratios'].values())


def test_quick_run_scaling_fleet_and_loops(quick_run):
    res = json.loads(quick_run[1].strip().splitlines()[-1])
    rows = res['horizons']['rows']
    assert [r['N'] for r in rows] == list(bench.QUICK['horizons'])
    assert all(positive(r['p50_ms']) and positive(r['cpu_p50_ms']) for r in rows)
    # interleaved rounds: each row's p50 is its best round's
    assert res['horizons']['rounds'] == bench.QUICK['scale_rounds']
    for r in rows:
        assert len(r['rounds_p50_ms']) == bench.QUICK['scale_rounds']
        assert r['p50_ms'] == min(r['rounds_p50_ms'])
    # the production solver's Clarabel iterations are counted (and cost a positive time)
    # a warm simplex start may need no iteration: the median count can be 0
    assert all(r['iters_p50'] >= 0 and positive(r['iter_us_p50']) for r in rows)
    assert math.isfinite(res['horizons']['iteration_exponent'])
    assert math.isfinite(res['horizons']['exponent'])
    assert math.isfinite(res['horizons']['cpu_exponent'])
    # the warm start against the cold solve on the same problems, the production backend
    # (HiGHS) and the Clarabel backend: the same optima
    warm = res['warm_start']
    assert warm['steps'] == bench.QUICK['scale_steps']
    for rows in (warm['rows'], warm['clarabel']):
        assert [r['N'] for r in rows] == list(bench.QUICK['horizons'])
    for r in warm['rows'] + warm['clarabel']:
        # every solve after the first continues the run and is warm-started
        assert r['warm_solves'] == bench.QUICK['scale_steps'] - 1
        assert 0 <= r['warm_fallbacks'] <= r['warm_solves']
        assert r['objective_rel_diff'] <= 1e-6
        keys = ('cold_iters_p50', 'cold_p50_ms', 'warm_p50_ms', 'warm_over_cold')
        assert all(positive(r[k]) for k in keys), r
        # a warm simplex start may need no iteration: the median count can be 0
        assert r['warm_iters_p50'] >= 0
    # a simplex solve from scratch takes more iterations than one from the last basis
    assert all(r['cold_iters_p50'] > r['warm_iters_p50'] for r in warm['rows'])
    assert warm['clarabel_min_n'] > max(bench.QUICK['horizons'])
    full = res['full_horizon']
    assert full['steps'] == bench.QUICK['full_steps'] and positive(full['production_s'])
    assert full['max_violation'] <= 1e-6 and full['cost'] >= 0.0
    assert positive(full['production_ref_s']) and positive(full['cvxpy_ref_s'])
    ref = full['cvxpy_ref_cost']
    assert abs(full['production_ref_cost'] - ref) <= 1e-6 * max(abs(ref), 100.0)
    assert [f['sites'] for f in res['fleet']] == list(bench.QUICK['sites'])
    for row in res['fleet']:
        assert positive(row['period_ms']) and positive(row['per_site_ms'])
        assert row['per_site_ms'] == pytest.approx(row['period_ms'] / row['sites'])
        assert positive(row['python_kb_per_site'])
        # a difference of the process's RSS: negative when the allocator gave memory back
        assert row['rss_mb_per_site'] is None or math.isfinite(row['rss_mb_per_site'])
        if 'ros_skipped' in row:
            continue
        # the ROS sites ran the core sites' closed loops, every step
        assert row['ros_bit_equal'] and row['ros_missed'] == 0
        assert positive(row['ros_period_ms']) and positive(row['ros_setup_s'])
        assert row['ros_per_site_ms'] == pytest.approx(row['ros_period_ms'] / row['sites'])
    ros = res['ros']
    assert 'skipped' in ros or (positive(ros['ratio']) and ros['missed'] == 0)
    for key in ('c_over_a_p50', 'c_over_a_cpu_p50', 'horizon_cpu_exponent', 'ros_over_core',
                'ros_over_core_cpu', 'ros_over_core_min', 'ros_over_core_at_most_1_5'):
        assert key in res['targets']


def test_quick_run_backends_core_loop_and_backtest(quick_run):
    text = quick_run[1].strip().splitlines()
    res = json.loads(text[-1])
    report = '\n'.join(text[:-1])
    # HiGHS and Clarabel side by side: the same loop, the same total to solver tolerance
    side = res['backends']
    assert side['steps'] == bench.QUICK['steps'] and side['N'] == 48
    clarabel, highs = side['rows']['clarabel'], side['rows']['highs']
    # the production backend is HiGHS (Clarabel behind it): its row is the core loop's
    assert highs['total_cost'] == pytest.approx(res['latency']['core_loop_cost'], rel=1e-9)
    assert all(positive(highs[k]) for k in ('p50_ms', 'p95_ms', 'cpu_p50_ms', 'loop_wall_s'))
    assert highs['fallback_steps'] == 0 and highs['max_violation'] <= 1e-6
    assert side['total_rel_diff'] <= 1e-4
    assert side['highs_over_clarabel_p50'] == pytest.approx(
        highs['p50_ms'] / clarabel['p50_ms'])
    assert res['targets']['highs_over_clarabel_p50'] == side['highs_over_clarabel_p50']
    for label in bench.BACKEND_ROWS.values():
        assert label in report
    # the full core loop: the default scenario's 1152 steps, the same total every time
    core = res['core_loop']
    assert core['steps'] == 1152 and len(core['wall_s']) == bench.QUICK['reps']
    assert core['same_cost'] and core['median_s'] == pytest.approx(np.median(core['wall_s']))
    assert len(core['cpu_s']) == len(core['wall_s']) and all(map(positive, core['cpu_s']))
    assert res['targets']['core_loop_s'] == core['median_s']
    # the production backend is HiGHS: the Python of a step is part of the step
    assert 0.0 < core['python_ms'] < core['per_step_ms']
    assert f'{core["python_ms"]:.3f} ms' in report
    assert res['targets']['core_loop_cpu_s'] == core['cpu_median_s']
    assert res['targets']['core_loop_at_most_0_6'] == (core['median_s'] <= 0.6)
    # the backtest: three controllers, none below the optimum, none above grid only
    year = res['backtest']
    assert year['steps'] == bench.QUICK['backtest_steps'] and year['months'] >= 1
    assert set(year['controllers']) == {'pgmpc', 'mpc', 'policy'}
    tol = 1e-6 * year['grid_only']
    for name, row in year['controllers'].items():
        assert year['optimum_cost'] - tol <= row['cost'] <= year['grid_only'] + tol, name
        assert 0.0 <= row['capture'] <= 1.0 + 1e-6 and row['max_violation'] <= 1e-5
        assert positive(row['wall_s'])
    assert positive(year['wall_s']) and year['wall_s'] >= year['controllers']['pgmpc']['wall_s']
    assert positive(year['cpu_s'])
    # a shorter backtest than a year is reported, not checked against the year's bound
    assert res['targets']['backtest_s'] is None and res['targets']['backtest_at_most_60'] is None


def test_quick_run_targets_follow_their_figures(quick_run):
    res = json.loads(quick_run[1].strip().splitlines()[-1])
    t = res['targets']
    assert t['c_over_a_p50'] == pytest.approx(res['ratios']['c'])
    assert t['c_over_a_p50_at_least_10'] == (
        min(t['c_over_a_p50'], t['c_over_a_cpu_p50']) >= 10.0)
    assert t['horizon_exponents_at_most_1_1'] == (
        max(t['horizon_exponent'], t['horizon_cpu_exponent']) <= 1.1)
    # the CVXPYgen row is not run in the quick configuration, and says why
    g = res['latency']['paths']['g']
    assert g['skipped'].startswith('--quick')
    assert t['codegen_over_a_p50'] is None and t['codegen_over_a_p50_at_least_3'] is None
    assert any(note.startswith('(g) skipped: --quick') for note in res['notes'])
    lines = quick_run[1].splitlines()
    assert '  CVXPYgen (g)/(a) p50 >= 3: -: not checked' in lines
    verdict = 'met' if t['core_loop_at_most_0_6'] else 'NOT met'
    assert (f'  full 1152-step core loop <= 0.6 s: {t["core_loop_s"]:.3f} s (CPU '
            f'{t["core_loop_cpu_s"]:.3f} s): {verdict}') in lines


def test_codegen_row_says_why_it_cannot_run():
    from pgmpc_ros.cli.bench.codegen import unavailable
    reason = unavailable()
    if importlib.util.find_spec('cvxpygen') is None:
        assert reason.startswith('cvxpygen not installed')
    else:
        assert reason is None or reason.startswith('no C compiler')


def test_quick_run_ros_loop_variants(quick_run):
    from pgmpc_ros.nodes.spinning import events_executor_available
    text = quick_run[1].strip().splitlines()
    res = json.loads(text[-1])
    ros = res['ros']
    if 'skipped' in ros:
        pytest.skip(f'ROS loop skipped: {ros["skipped"]}')
    # the ROS closed loop is the core loop, bit for bit, with and without the recorder
    assert ros['bit_equal'] and ros['rejected'] == 0
    assert len(ros['core_wall_s']) == ros['reps'] == bench.QUICK['reps']
    assert len(ros['core_solve_ms']) == ros['reps'] and all(map(positive, ros['core_solve_ms']))
    assert len(ros['core_cpu_s']) == ros['reps'] and all(map(positive, ros['core_cpu_s']))
    for variant, label in bench.ROS_VARIANTS.items():
        assert len(ros[f'{variant}_wall_s']) == len(ros[f'{variant}_cpu_s']) == ros['reps']
        assert all(map(positive, ros[f'{variant}_cpu_s']))
        assert positive(ros[f'{variant}_cpu_ratio'])
        fastest = min(ros[f'{variant}_wall_s']) / min(ros['core_wall_s'])
        assert ros[f'{variant}_min_ratio'] == pytest.approx(fastest)
        assert all(map(positive, ros[f'{variant}_solve_ms']))
        assert positive(ros[f'{variant}_ratio'])
        assert label in '\n'.join(text[:-1])
    for kind in ('ratio', 'cpu_ratio', 'min_ratio'):
        assert ros[kind] == ros[f'ros_{kind}']
    # the overhead per step is ROS minus core wall time, in ms per step
    diffs = np.subtract(ros['ros_wall_s'], ros['core_wall_s']) * 1e3 / ros['steps']
    assert ros['overhead_ms'] == pytest.approx(float(np.median(diffs)))
    fastest = (min(ros['ros_wall_s']) - min(ros['core_wall_s'])) * 1e3 / ros['steps']
    assert ros['min_overhead_ms'] == pytest.approx(fastest)
    assert f'ROS adds per step: {ros["overhead_ms"]:.3f} ms' in '\n'.join(text[:-1])
    # the floor: the loop's messages alone, after each repetition, and its ratio
    assert len(ros['floor_s']) == ros['reps'] and all(map(positive, ros['floor_s']))
    assert ros['floor_ms'] == pytest.approx(float(np.median(ros['floor_s'])) * 1e3
                                            / ros['steps'])
    floor_ratios = np.add(ros['core_wall_s'], ros['floor_s']) / ros['core_wall_s']
    assert ros['floor_ratio'] == pytest.approx(float(np.median(floor_ratios)))
    assert f'{ros["floor_ms"]:.3f} ms a step' in '\n'.join(text[:-1])
    # the verdict holds for each of the three ratios
    verdict = res['targets']['ros_over_core_at_most_1_5']
    assert verdict == (max(ros['ratio'], ros['cpu_ratio'], ros['min_ratio']) <= 1.5)
    assert ros['ros_executor'] == ('events' if events_executor_available() else 'single')
    assert ros['recorder_executor'] == ros['single_executor'] == 'single'
    assert ros['topic_executor'] == ros['ros_executor']


def test_percentiles_and_fit():
    stats = percentiles([0.001, 0.002, 0.003])
    assert stats == {'p50_ms': pytest.approx(2.0), 'p95_ms': pytest.approx(2.9),
                     'max_ms': pytest.approx(3.0), 'n': 3}
    N = np.array([24, 48, 96])
    assert fit_exponent(N, 0.5 * N ** 1.0) == pytest.approx(1.0)
    assert fit_exponent(N, 0.5 * N ** 2.0) == pytest.approx(2.0)


def test_tiled_scenario_is_the_default_where_it_fits():
    from pgmpc_ros.energy.scenario import default_scenario
    base = default_scenario()
    same = bench.tiled_scenario(1152, 48)
    np.testing.assert_array_equal(same.w, base.w)
    long = bench.tiled_scenario(11520, 1)
    assert long.prices.size == 11522
    np.testing.assert_array_equal(long.prices[1152:2304], base.prices[:1152])


@pytest.mark.parametrize('argv', [['--steps', '0'], ['--horizons', 'a,b'], ['--sites', '0'],
                                  ['--sample', '0'], ['--reps', '0'], ['--bogus']])
def test_bad_input_is_one_line_and_status_2(argv, capsys):
    assert bench.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith('pgmpc_bench: error:') and '\n' not in err
