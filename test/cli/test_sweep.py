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

"""``pgmpc_sweep`` (CSV, heatmap, d = 0 marking, paper order) and the progress helper."""

import csv
import io

from matplotlib.image import imread
import numpy as np
from pgmpc_ros.cli.progress import progress_bar, progress_enabled, step_hook, track
from pgmpc_ros.cli.sweep import (Cell, COLUMNS, d_is_zero, d_value, evaluate,
                                 lipschitz_bound, main, parse_lipschitz, sequential_pick)
from pgmpc_ros.core.closed_loop import full_horizon_optimum
from pgmpc_ros.energy.scenario import default_scenario
from pgmpc_ros.solvers.factory import optimum_solver
import pytest

STEPS = 48
X0 = '0,0'


def read_csv(path):
    with path.open(newline='') as handle:
        rows = list(csv.reader(handle))
    return rows[0], [dict(zip(rows[0], row)) for row in rows[1:]]


@pytest.fixture(scope='module')
def scenario():
    return default_scenario(steps=STEPS).replace(x0=np.array([0.0, 0.0]))


def test_grid_on_two_workers_writes_csv_and_heatmap(tmp_path, capsys, scenario):
    rc = main(['--taus', '0,840', '--rhos', '0.5,2', '--steps', str(STEPS), '--x0', X0,
               '--workers', '2', '--lipschitz', '1.0', '--out-dir', str(tmp_path)])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert err == ''  # stderr is not a terminal: no bar
    header, rows = read_csv(tmp_path / 'sweep.csv')
    assert tuple(header) == COLUMNS
    assert [(float(r['tau']), float(r['rho'])) for r in rows] == [
        (0.0, 0.5), (0.0, 2.0), (840.0, 0.5), (840.0, 2.0)]
    assert {r['stage'] for r in rows} == {'grid'}
    # d = 0 at tau = 0 and where rho >= L = 1; d = (L - rho) tau otherwise.
    assert [r['d_zero'] for r in rows] == ['1', '1', '0', '1']
    assert [r['d'] for r in rows] == ['0', '0', '420', '0']
    optimum = full_horizon_optimum(scenario.ocp, scenario.x0, scenario.w, STEPS,
                                   optimum_solver).total_cost
    for r in rows:
        cost = float(r['cost'])
        assert cost >= optimum - 1e-6
        assert float(r['pct_above_optimum']) == pytest.approx(
            100 * (cost / optimum - 1), abs=1e-3)
        assert float(r['max_violation']) <= 1e-6
        assert int(r['fallback_steps']) >= 0
    # A worker's cell is the same run as in this process.
    cell = evaluate(scenario, 840.0, 0.5)
    assert float(rows[2]['cost']) == pytest.approx(cell.cost, rel=1e-9)
    image = imread(tmp_path / 'sweep.png')
    assert (tmp_path / 'sweep.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert image.shape[0] > 200 and image.shape[1] > 600
    lines = out.splitlines()
    assert lines[0].startswith('full-horizon optimum: ')
    assert lines[1] == 'd = 0 marked at tau = 0 and rho >= L = 1'
    assert lines[2].startswith('paper order (tau at rho=2, then rho): ')
    assert lines[-1] == f'wrote {tmp_path / "sweep.csv"} and {tmp_path / "sweep.png"}'


def test_sequential_mode_sweeps_tau_at_rho0_then_rho_at_the_best_tau(tmp_path, capsys):
    rc = main(['--mode', 'sequential', '--taus', '0,840', '--rhos', '0.5', '--rho0', '2',
               '--steps', str(STEPS), '--x0', X0, '--workers', '1', '--quiet',
               '--lipschitz', 'none', '--out-dir', str(tmp_path)])
    out, err = capsys.readouterr()
    assert rc == 0, err
    _, rows = read_csv(tmp_path / 'sweep.csv')
    first = [r for r in rows if r['stage'] == 'tau']
    second = [r for r in rows if r['stage'] == 'rho']
    assert [(float(r['tau']), float(r['rho'])) for r in first] == [(0.0, 2.0), (840.0, 2.0)]
    best_tau = min(first, key=lambda r: float(r['cost']))['tau']
    assert [(r['tau'], float(r['rho'])) for r in second] == [(best_tau, 0.5)]
    # Without --lipschitz only tau = 0 is known to give d = 0.
    assert [r['d_zero'] for r in rows] == ['1', '0', '1' if best_tau == '0.0' else '0']
    assert (tmp_path / 'sweep.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert 'd = 0 marked at tau = 0\n' in out


def test_default_lipschitz_is_the_rule_policy_bound(scenario):
    from pgmpc_ros.energy.lipschitz import rule_policy_lipschitz_bound
    L = lipschitz_bound(scenario)
    assert L == pytest.approx(rule_policy_lipschitz_bound(
        scenario.params, scenario.prices[:STEPS + scenario.N], 1.0))
    # The bound is max_k c(p(k)) with c(p) >= eta2 p: at least eta2 max(p) over the window.
    assert L >= scenario.params.eta2 * scenario.prices[:STEPS + scenario.N].max() - 1e-12
    assert parse_lipschitz('auto', scenario) == L
    assert parse_lipschitz('none', scenario) is None
    assert parse_lipschitz('2.5', scenario) == 2.5


def test_sequential_pick_takes_tau_at_rho0_first_then_rho():
    def cell(tau, rho, cost):
        return Cell('grid', tau, rho, cost, 0.0, 0, 0.0)
    # The grid's best cell (tau 2, rho 1) is not the sequential pick at rho0 = 3.
    cells = [cell(0, 1, 50), cell(0, 3, 50), cell(1, 1, 40), cell(1, 3, 30),
             cell(2, 1, 10), cell(2, 3, 35)]
    assert sequential_pick(cells, 3.0) == (1, 3)
    assert sequential_pick(cells, 1.0) == (2, 1)
    assert sequential_pick(cells, 2.9) == (1, 3)  # the nearest grid rho stands in for rho0
    # Ties: the smaller tau, then the larger rho (closer to the policy).
    ties = [cell(0, 1, 5), cell(1, 1, 5), cell(0, 2, 5), cell(1, 2, 5)]
    assert sequential_pick(ties, 1.0) == (0, 2)
    # Solver round-off (1e-9 relative) is a tie, a real difference (1e-3) is not.
    noisy = [cell(0, 1, 1000.0), cell(1, 1, 1000.0 - 1e-6), cell(2, 1, 999.0)]
    assert sequential_pick(noisy[:2], 1.0) == (0, 1)
    assert sequential_pick(noisy, 1.0) == (2, 1)


def test_d_zero_marking():
    assert d_is_zero(0.0, 0.1, None) and d_value(0.0, 0.1, None) == 0.0
    assert not d_is_zero(10.0, 5.0, None) and d_value(10.0, 5.0, None) is None
    assert d_is_zero(10.0, 5.0, 5.0) and d_value(10.0, 5.0, 5.0) == 0.0
    assert not d_is_zero(10.0, 4.0, 5.0) and d_value(10.0, 4.0, 5.0) == 10.0


@pytest.mark.parametrize('argv, words', [
    (['--rhos', '0,1'], '--rhos: every value must be finite and > 0'),
    (['--taus', '-1'], '--taus: every value must be finite and >= 0'),
    (['--taus', 'a,b'], '--taus takes a comma list'),
    (['--taus', ','], '--taus takes a comma list'),
    (['--workers', '0'], '--workers must be >= 1'),
    (['--x0', '1'], '--x0'),
    (['--x0', '9999,0'], 'outside the battery bounds'),
    (['--steps', '5000'], 'price profile has'),
    (['--prices', 'missing.csv'], 'price file not found'),
    (['--lipschitz', 'nan'], '--lipschitz takes a number >= 0, auto or none'),
    (['--lipschitz', '-1'], '--lipschitz takes a number >= 0, auto or none'),
    (['--mode', 'spiral'], 'invalid choice'),
    (['--out-dir', 'afile'], 'is not a directory'),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch, argv, words):
    monkeypatch.chdir(tmp_path)
    (tmp_path / 'afile').write_text('x')
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == ''
    assert err.count('\n') == 1 and err.startswith('pgmpc_sweep: error: ')
    assert words in err
    assert not (tmp_path / 'sweep.csv').exists()


class FakeTerminal(io.StringIO):
    """A text stream that says it is a terminal."""

    def isatty(self):
        return True


def test_progress_is_quiet_off_a_terminal_and_with_quiet():
    pipe, tty, quiet_tty = io.StringIO(), FakeTerminal(), FakeTerminal()
    assert not progress_enabled(stream=pipe)
    assert progress_enabled(stream=tty)
    assert not progress_enabled(quiet=True, stream=tty)
    disabled = []
    for stream, quiet in ((pipe, False), (tty, False), (quiet_tty, True)):
        with progress_bar(5, 'demo', quiet=quiet, stream=stream) as bar:
            hook = step_hook(bar)
            for k in range(5):
                hook(k)
            disabled.append(bar.disable)
    assert disabled == [True, False, True]
    assert pipe.getvalue() == '' and quiet_tty.getvalue() == ''
    assert 'demo' in tty.getvalue() and '5/5' in tty.getvalue()
    shown = FakeTerminal()
    assert list(track(range(3), desc='t', stream=shown)) == [0, 1, 2]
    assert '3/3' in shown.getvalue()


def test_the_printed_percentage_of_a_zero_optimum_is_no_nan():
    from pgmpc_ros.cli.sweep import vs_optimum
    assert vs_optimum(105.0, 100.0) == '(+5.0% vs optimum)'
    assert vs_optimum(3.0, 0.0) == '(no % vs optimum)'
    assert vs_optimum(3.0, None) == '(no % vs optimum)'
