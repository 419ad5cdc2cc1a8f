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

"""Every command takes its guide policy (``p_bar_mode``, ...) from ``--params-file``."""

import csv
import json
import math

from pgmpc_ros.cli import compare, demo, mismatch, sweep
from pgmpc_ros.cli.args import scenario_from_args
from pgmpc_ros.energy.backtest import closed_loop, Period
from pgmpc_ros.energy.policies import GuideSettings
import pytest

#: Three days of hourly prices whose level rises day by day (a fixed threshold of 1.2 sits
#: below the whole last day; a trailing quantile follows the level).
ROWS = ''.join(f'2024-01-0{1 + h // 24}T{h % 24:02d}:00:00+01:00,'
               f'{(1 + h // 24) * (60.0 + 50.0 * math.sin(h / 3.0))}\n' for h in range(72))
FIXED = """
/**/pgmpc_node:
  ros__parameters:
    horizon: 8
    p_bar: 1.2
"""
TRAILING = FIXED + """    p_bar_mode: trailing_quantile
    p_bar_window: 12
    p_bar_quantile: 0.4
"""
GUIDE = GuideSettings('trailing_quantile', 12, 0.4)


@pytest.fixture
def files(tmp_path):
    prices = tmp_path / 'hours.csv'
    prices.write_text('timestamp,price_eur_per_mwh\n' + ROWS)
    out = {'prices': prices}
    for name, text in (('fixed', FIXED), ('trailing', TRAILING)):
        out[name] = tmp_path / f'{name}.yaml'
        out[name].write_text(text)
    return out


def market_argv(files, site, steps=40):
    return ['--prices', str(files['prices']), '--price-scale', '0.01',
            '--params-file', str(files[site]), '--steps', str(steps)]


def last_json(capsys):
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_the_scenario_of_a_params_file_carries_its_guide_policy(files):
    ns = compare.build_parser().parse_args(market_argv(files, 'trailing'))
    assert scenario_from_args(ns).guide == GUIDE
    ns = compare.build_parser().parse_args(market_argv(files, 'fixed'))
    assert scenario_from_args(ns).guide == GuideSettings()


def test_compare_runs_the_trailing_policy_of_the_params_file(capsys, files):
    costs = {}
    for site in ('fixed', 'trailing'):
        argv = market_argv(files, site) + ['--controllers', 'pgmpc,policy', '--json']
        assert compare.main(argv) == 0
        costs[site] = last_json(capsys)
    assert costs['trailing']['policy']['cost'] != pytest.approx(costs['fixed']['policy']['cost'])
    assert costs['trailing']['pgmpc']['cost'] != pytest.approx(costs['fixed']['pgmpc']['cost'])
    # the backtest's closed loop with the same guide policy: the one mechanism
    ns = compare.build_parser().parse_args(market_argv(files, 'fixed'))
    period = Period(scenario_from_args(ns).replace(guide=GUIDE))
    for name in ('pgmpc', 'policy'):
        assert costs['trailing'][name]['cost'] == closed_loop(name, period).total_cost


def test_a_trailing_guide_is_not_the_papers_setting(tmp_path):
    site = tmp_path / 'site.yaml'
    site.write_text('/**/pgmpc_node:\n  ros__parameters:\n    p_bar_mode: trailing_quantile\n')
    parse = compare.build_parser().parse_args
    assert compare.is_paper_setting(scenario_from_args(parse([])))
    assert not compare.is_paper_setting(scenario_from_args(parse(['--params-file', str(site)])))


def test_sweep_runs_the_trailing_policy_of_the_params_file(capsys, files, tmp_path):
    costs, marks = {}, {}
    for site in ('fixed', 'trailing'):
        out = tmp_path / site
        argv = market_argv(files, site) + ['--taus', '0', '--rhos', '0.5', '--quiet',
                                           '--out-dir', str(out)]
        assert sweep.main(argv) == 0
        marks[site] = capsys.readouterr().out.splitlines()[1]
        with open(out / 'sweep.csv', newline='') as handle:
            costs[site] = float(next(csv.DictReader(handle))['cost'])
    # the analytic Lipschitz bound is the fixed rule's: not claimed for a moving threshold
    assert marks['fixed'].startswith('d = 0 marked at tau = 0 and rho >= L = ')
    assert marks['trailing'] == 'd = 0 marked at tau = 0'
    # tau = 0: PG-MPC applies the guide policy's rollout, whose threshold moved
    assert costs['trailing'] != pytest.approx(costs['fixed'])
    ns = sweep.build_parser().parse_args(market_argv(files, 'fixed'))
    scenario = scenario_from_args(ns)
    period = Period(scenario.replace(guide=GUIDE,
                                     terminal=scenario.terminal.__class__(0.0, 0.5)))
    assert costs['trailing'] == pytest.approx(closed_loop('pgmpc', period).total_cost,
                                              rel=1e-9)


def test_mismatch_runs_the_trailing_policy_of_the_params_file(capsys, files):
    costs = {}
    for site in ('fixed', 'trailing'):
        argv = market_argv(files, site) + ['--controllers', 'policy,pgmpc', '--json']
        assert mismatch.main(argv) == 0
        costs[site] = {r['controller']: r['mismatched_cost'] for r in last_json(capsys)['rows']}
    for name in ('policy', 'pgmpc'):
        assert costs['trailing'][name] != pytest.approx(costs['fixed'][name]), name


@pytest.mark.parametrize('controller, source', [('policy', 'inline'), ('pgmpc', 'inline'),
                                                ('pgmpc', 'topic')])
def test_demo_runs_the_trailing_policy_of_the_params_file_through_ros(
        ros_isolated, capsys, files, controller, source):
    records = {}
    for site in ('fixed', 'trailing'):
        argv = market_argv(files, site, steps=16) + [
            '--controller', controller, '--policy-source', source, '--baselines', controller,
            '--json', '--quiet']
        assert demo.main(argv) == 0
        records[site] = last_json(capsys)[controller]
    for record in records.values():
        assert record['source'] == 'ros' and record['missed'] == 0
        assert record['rel_diff'] <= 1e-6       # ROS equals the core with the same policy
    assert records['trailing']['cost'] != pytest.approx(records['fixed']['cost'])
