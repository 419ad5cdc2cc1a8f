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
``pgmpc_tune`` and ``pgmpc_backtest`` on the shipped prices: a small held-out split.

Tuned on two days, backtested on the two days after them with day-ahead forecasts; the
tuned file is a parameter file the site configuration and the backtest read.
"""

import json

from pgmpc_ros.cli import backtest, tune
from pgmpc_ros.energy.shipped import config_file, MARKET_EXCERPT
from pgmpc_ros.energy.site_config import load_site
import pytest

PRICES = str(config_file(MARKET_EXCERPT))
BASE = """/**/plant_sim_node:
  ros__parameters:
    x0: [0.0, 0.0]
/**/pgmpc_node:
  ros__parameters:
    rho: 0.3
"""
TUNE_PERIOD = ['--start', '2023-02-06T00:00:00+01:00', '--end', '2023-02-08T00:00:00+01:00']
TEST_PERIOD = ['--start', '2023-02-08T00:00:00+01:00', '--end', '2023-02-10T00:00:00+01:00']


@pytest.fixture(scope='module')
def tuned(tmp_path_factory):
    folder = tmp_path_factory.mktemp('tune')
    base = folder / 'base.yaml'
    base.write_text(BASE)
    out = folder / 'tuned.yaml'
    rc = tune.main(['--prices', PRICES, '--price-scale', '0.001', '--params-file', str(base),
                    '--forecast', 'day-ahead', *TUNE_PERIOD, '-o', str(out), '--quiet'])
    assert rc == 0
    return out


def test_tuned_file_is_a_complete_parameter_file_with_its_header(tuned):
    text = tuned.read_text()
    lines = text.splitlines()
    assert lines[0].startswith('# Tuned by pgmpc_tune on be_day_ahead_excerpt.csv')
    assert lines[1] == ('# History: 2023-02-06T00:00:00+01:00 to 2023-02-08T00:00:00+01:00 '
                        '(96 steps of 1800 s).')
    site = load_site(tuned)
    controller = site.sections['pgmpc_node']
    assert controller['p_bar_mode'] == 'trailing_quantile'
    assert site.forecast == 'day_ahead' and site.x0 == (0.0, 0.0)
    assert f'tau {site.terminal.tau:g}, rho {site.terminal.rho:g}' in lines[2]
    # the base file's sections and the shipped defaults it does not set both survive
    assert site.params.u3_bar == 50.0 and 'state_tolerance' in site.sections['policy_node']
    assert site.sections['policy_node']['p_bar_mode'] == 'fixed'     # evaluated inline


def test_held_out_backtest_with_the_tuned_file(tuned, capsys, tmp_path):
    capsys.readouterr()
    plot = tmp_path / 'backtest.png'
    rc = backtest.main(['--prices', PRICES, '--price-scale', '0.001', '--params-file',
                        str(tuned), *TEST_PERIOD, '--json', '--plot', str(plot), '--quiet'])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert 'forecast day_ahead, guide trailing_quantile; costs in EUR' in out
    record = json.loads(out.strip().splitlines()[-1])
    assert [m['month'] for m in record['months']] == ['2023-02']
    total = record['total']
    for name in ('pgmpc', 'mpc', 'policy'):
        assert set(total[name]) == {'cost', 'capture', 'max_violation'}
        assert total[name]['max_violation'] <= 1e-6
        assert total['optimum'] <= total[name]['cost'] + 1e-6
        assert total[name]['capture'] == pytest.approx(
            (total['grid_only'] - total[name]['cost'])
            / (total['grid_only'] - total['optimum']))
    assert plot.stat().st_size > 10_000


@pytest.mark.parametrize('argv, words', [
    (['--controllers', 'pgmpc,lqr'], '--controllers takes a comma list'),
    (['--start', '2023-02-08T00:10:00+01:00'], 'is not a step of the price series'),
    (['--start', 'tomorrow'], "--start 'tomorrow' is not ISO 8601"),
    (['--forecast', 'oracle'], 'forecast must be perfect or day-ahead'),
    (['--params-file', 'missing.yaml'], 'parameter file not found'),
])
def test_bad_input_is_one_line_and_exit_2(capsys, argv, words):
    rc = backtest.main(['--prices', PRICES, '--price-scale', '0.001', *argv])
    out, err = capsys.readouterr()
    assert rc == 2 and out == ''
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('pgmpc_backtest: error:') \
        and words in lines[0], err


def test_tune_without_output_is_exit_2(capsys):
    rc = tune.main(['--prices', PRICES])
    _, err = capsys.readouterr()
    assert rc == 2 and 'the following arguments are required: -o/--output' in err


def test_complete_file_keeps_namespaces_and_parameters_set_for_every_node():
    base = {'/**': {'ros__parameters': {'eta2': 0.9}},
            '/site_001/pgmpc_node': {'ros__parameters': {'horizon': 24}}}
    out = tune.complete_file(base, {'pgmpc_node': {'rho': 0.2}})
    assert out['/**'] == base['/**']
    controller = out['/site_001/pgmpc_node']['ros__parameters']
    assert controller['horizon'] == 24 and controller['rho'] == 0.2
    assert 'eta2' not in controller and controller['eta1'] == 0.99    # /** still sets eta2
    assert '/**/pgmpc_node' not in out and 'x0' in out['/**/plant_sim_node']['ros__parameters']
