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

"""Market price files on the command line: bad input is one line and exit 2, no traceback."""

import json
import subprocess
import sys

from pgmpc_ros.cli.compare import main
from pgmpc_ros.energy.scenario import ScenarioError
import pytest

HOURS = ''.join(f'2024-01-0{1 + h // 24}T{h % 24:02d}:00:00+01:00,{(h % 24) * 10.0 - 40.0}\n'
                for h in range(72))

BAD = {
    'stamp.csv': ('timestamp,price\n2024-01-01T00:00:00Z,1.0\nnoon,2.0\n', ':3: timestamp'),
    'repeat.csv': ('timestamp,price\n2024-01-01T00:00:00Z,1.0\n2024-01-01T00:00:00Z,2.0\n',
                   ':3: timestamp'),
    'back.csv': ('timestamp,price\n2024-01-01T01:00:00Z,1.0\n2024-01-01T00:00:00Z,2.0\n',
                 'goes back'),
    'gap.csv': ('timestamp,price\n2024-01-01T00:00:00Z,1\n2024-01-01T01:00:00Z,1\n'
                '2024-01-01T05:00:00Z,1\n', ':4: gap: 3 missing'),
    'text.csv': ('timestamp,price\n2024-01-01T00:00:00Z,1.0\n2024-01-01T01:00:00Z,high\n',
                 ':3: price'),
    'nan.csv': ('timestamp,price\n2024-01-01T00:00:00Z,nan\n2024-01-01T01:00:00Z,1.0\n',
                'not finite'),
}


def run_cli(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize('name', sorted(BAD))
def test_bad_price_file_is_one_line_naming_the_line_and_exit_2(capsys, tmp_path, name):
    content, message = BAD[name]
    path = tmp_path / name
    path.write_text(content)
    rc, out, err = run_cli(capsys, '--prices', str(path), '--steps', '4', '--horizon', '2')
    assert rc == 2 and out == ''
    lines = err.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and message in lines[0], err


def test_bad_price_file_from_the_console_has_no_traceback(tmp_path):
    path = tmp_path / 'gap.csv'
    path.write_text(BAD['gap.csv'][0])
    done = subprocess.run([sys.executable, '-m', 'pgmpc_ros.cli.compare', '--prices',
                           str(path)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stdout == ''
    assert done.stderr.strip().splitlines() == [
        f'pgmpc_compare: error: {path}:4: gap: 3 missing interval(s) of 3600 s after '
        '2024-01-01T01:00:00Z (--fill hold holds the last price over gaps)']


def test_hourly_file_with_negative_prices_runs(capsys, tmp_path):
    path = tmp_path / 'hours.csv'
    path.write_text('timestamp,price_eur_per_mwh\n' + HOURS)
    rc, out, err = run_cli(capsys, '--prices', str(path), '--steps', '48', '--horizon', '24',
                           '--controllers', 'optimum,pgmpc,mpc,policy', '--json')
    assert rc == 0, err
    record = json.loads(out.strip().splitlines()[-1])
    for name, rec in record.items():
        assert rec['max_violation'] <= 1e-6, name
    assert record['optimum']['cost'] <= record['pgmpc']['cost'] + 1e-6


SITE = """
/**/plant_sim_node:
  ros__parameters:
    x0: [600.0, 12000.0]
/**/pgmpc_node:
  ros__parameters:
    p_bar: 0.9
    horizon: 12
    tau: 900.0
    rho: 0.8
"""


def hourly(tmp_path, hours=72, gap_after=None):
    rows = HOURS.splitlines()[:hours]
    if gap_after is not None:
        del rows[gap_after:gap_after + 2]
    path = tmp_path / 'hours.csv'
    path.write_text('timestamp,price_eur_per_mwh\n' + '\n'.join(rows) + '\n')
    return path


def json_of(out):
    return json.loads(out.strip().splitlines()[-1])


def test_params_file_sets_the_site_and_flags_override_it(capsys, tmp_path):
    from pgmpc_ros.core.problem import TerminalIngredients
    from pgmpc_ros.energy.model import EnergyParams
    from pgmpc_ros.energy.prices import load_price_series
    from pgmpc_ros.energy.runs import run
    from pgmpc_ros.energy.scenario import Scenario
    site, prices = tmp_path / 'site.yaml', hourly(tmp_path)
    site.write_text(SITE)
    rc, out, err = run_cli(capsys, '--prices', str(prices), '--price-scale', '0.01',
                           '--params-file', str(site), '--rho', '1.2', '--steps', '30',
                           '--controllers', 'pgmpc,policy', '--json', '--forecast',
                           'day-ahead')
    assert rc == 0, err
    series = load_price_series(prices, scale=0.01)
    scenario = Scenario(prices=series.prices, x0=[600.0, 12000.0], steps=30, N=12,
                        terminal=TerminalIngredients(900.0, 1.2),
                        params=EnergyParams(p_bar=0.9), start=series.start,
                        forecast='day_ahead')
    record = json_of(out)
    assert record['pgmpc']['cost'] == run('pgmpc', scenario).total_cost
    assert record['policy']['cost'] == run('policy', scenario).total_cost


def test_a_timestamped_period_runs_whole_by_default(capsys, tmp_path):
    prices = hourly(tmp_path)
    rc, out, err = run_cli(capsys, '--prices', str(prices), '--price-scale', '0.01',
                           '--start', '2024-01-02T00:00:00+01:00',
                           '--end', '2024-01-03T12:00:00+01:00', '--horizon', '24',
                           '--controllers', 'policy', '--json')
    assert rc == 0, err
    from pgmpc_ros.cli.args import scenario_from_args
    from pgmpc_ros.cli.compare import build_parser
    scenario = scenario_from_args(build_parser().parse_args([
        '--prices', str(prices), '--start', '2024-01-02T00:00:00+01:00',
        '--end', '2024-01-03T12:00:00+01:00', '--horizon', '24']))
    assert scenario.steps == 72 - 24          # 36 hours of half-hour steps, less N


def test_fill_hold_fills_and_says_so(capsys, tmp_path):
    prices = hourly(tmp_path, gap_after=30)
    rc, out, err = run_cli(capsys, '--prices', str(prices), '--steps', '8', '--horizon', '4',
                           '--controllers', 'policy')
    assert rc == 2 and ':32: gap: 2 missing' in err
    rc, out, err = run_cli(capsys, '--prices', str(prices), '--steps', '8', '--horizon', '4',
                           '--controllers', 'policy', '--fill', 'hold')
    assert rc == 0 and 'filled 2 missing interval(s)' in err


@pytest.mark.parametrize('argv, words', [
    (['--start', 'yesterday'], "--start 'yesterday' is not ISO 8601"),
    (['--start', '2024-01-02T00:00:00'], 'no UTC offset'),
    (['--forecast', 'oracle'], 'perfect or day-ahead'),
    (['--params-file', '/nonexistent/site.yaml'], 'parameter file not found'),
    (['--fill', 'linear'], "invalid choice: 'linear'"),
])
def test_bad_market_flags_are_one_line_and_exit_2(capsys, tmp_path, argv, words):
    prices = hourly(tmp_path)
    rc, out, err = run_cli(capsys, '--prices', str(prices), '--steps', '4', *argv)
    assert rc == 2 and out == ''
    assert len(err.strip().splitlines()) == 1 and words in err, err


def test_start_without_a_price_file_is_refused(capsys):
    rc, out, err = run_cli(capsys, '--start', '2024-01-02T00:00:00Z')
    assert rc == 2 and 'need --prices FILE' in err


def test_theory_command_reports_the_cost_shift_of_negative_prices(capsys, tmp_path):
    from pgmpc_ros.cli import theory
    from pgmpc_ros.energy.model import cost_shift, EnergyParams
    prices = hourly(tmp_path)
    assert theory.main(['--prices', str(prices), '--price-scale', '0.01', '--pairs', '5',
                        '--steps', '20', '--horizon', '12']) == 0
    out = capsys.readouterr().out
    # the lowest price of the file is -0.4 EUR/kWh after scaling
    assert f'cost shift c = {cost_shift(EnergyParams(), -0.4):g} ' in out
    assert theory.main(['--gamma', '1.0']) == 2
    assert 'need 0 < gamma < 1' in capsys.readouterr().err


def test_shared_market_helpers_for_commands_that_need_the_whole_file(tmp_path):
    from pgmpc_ros.cli.args import (add_prices_argument, make_parser, series_from_args,
                                    site_from_args)
    parser = make_parser('pgmpc_x', None)
    add_prices_argument(parser, required=True)
    with pytest.raises(ScenarioError, match='--prices'):
        parser.parse_args([])
    prices = hourly(tmp_path)
    ns = parser.parse_args(['--prices', str(prices), '--start', '2024-01-02T00:00:00+01:00'])
    site = site_from_args(ns, forecast_default='day-ahead')
    assert site.forecast == 'day_ahead'
    assert site_from_args(ns).forecast == 'perfect'
    assert series_from_args(ns, site, period=False).steps == 144
    assert series_from_args(ns, site).steps == 96
