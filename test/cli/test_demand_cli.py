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

"""The CLIs on a price file with a ``demand`` column (compare, backtest, tune, demo, replay)."""

import json
import math

from demand_files import write_demand_file
import numpy as np
from pgmpc_ros.cli import backtest, compare
from pgmpc_ros.energy.runs import run
import pytest

STEPS = 3 * 48


@pytest.fixture
def demand_file(tmp_path):
    """Return a half-hour file of timestamp, price and demand, and its prices and demands."""
    path = tmp_path / 'demand.csv'
    prices, demand = write_demand_file(path, STEPS, seed=5)
    return path, prices, demand


@pytest.mark.parametrize('forecast', ['perfect', 'day-ahead'])
def test_compare_on_a_demand_file_keeps_every_step_balance(demand_file, capsys, forecast):
    path, _, _ = demand_file
    rc = compare.main(['--prices', str(path), '--horizon', '12', '--forecast', forecast,
                       '--json'])
    out, err = capsys.readouterr()
    assert rc == 0, err
    record = json.loads(out.strip().splitlines()[-1])
    assert set(record) == {'optimum', 'pgmpc', 'mpc', 'policy'}
    # the violation is taken against each step's own demand e(k), not e_ref
    assert all(r['max_violation'] <= 1e-6 for r in record.values())
    assert all(record['optimum']['cost'] <= r['cost'] + 1e-6 for r in record.values())


def test_backtest_on_a_demand_file_pays_each_step_demand_from_the_grid(demand_file, capsys):
    path, prices, demand = demand_file
    rc = backtest.main(['--prices', str(path), '--json', '--quiet'])
    out, err = capsys.readouterr()
    assert rc == 0, err
    total = json.loads(out.strip().splitlines()[-1])['total']
    steps = STEPS - 48      # the default horizon N = 48 ends the period N steps early
    assert total['grid_only'] == pytest.approx(float(np.sum(prices[:steps] * demand[:steps])))
    for name in ('pgmpc', 'mpc', 'policy'):
        assert total[name]['max_violation'] <= 1e-6
        assert total['optimum'] <= total[name]['cost'] + 1e-6


@pytest.mark.parametrize('command', ['mismatch', 'nonlinear', 'theory'])
def test_commands_with_their_own_plant_refuse_a_demand_column(demand_file, capsys, command):
    """Their plant or model keeps e_ref: one line naming the file, exit status 2."""
    import importlib
    path, _, _ = demand_file
    argv = ['--prices', str(path)] + (['--steps', '24'] if command == 'theory' else [])
    rc = importlib.import_module(f'pgmpc_ros.cli.{command}').main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and f'{path}: a demand column is not supported' in err[0]


def test_tune_on_a_demand_file_writes_a_file_the_backtest_takes(demand_file, capsys, tmp_path):
    from pgmpc_ros.cli import tune
    path, _, _ = demand_file
    out = tmp_path / 'tuned.yaml'
    rc = tune.main(['--prices', str(path), '-o', str(out), '--quiet'])
    assert rc == 0, capsys.readouterr().err
    import yaml
    sections = {key.split('/')[-1]: body['ros__parameters']
                for key, body in yaml.safe_load(out.read_text()).items()}
    # the nodes on a plant with this file get forecasts with demands: they must expect them
    assert sections['pgmpc_node']['demand'] is True
    assert sections['policy_node']['demand'] is True
    rc = backtest.main(['--prices', str(path), '--params-file', str(out), '--json', '--quiet'])
    text, err = capsys.readouterr()
    assert rc == 0, err
    total = json.loads(text.strip().splitlines()[-1])['total']
    assert all(total[name]['max_violation'] <= 1e-6 for name in ('pgmpc', 'mpc', 'policy'))


def test_demo_on_a_demand_file_equals_the_core_and_its_bag_replays(
        ros_isolated, demand_file, capsys, tmp_path):
    """The ROS nodes meet each step's demand; pgmpc_replay takes the bag with demand: true."""
    from pgmpc_ros.cli import demo, replay
    from pgmpc_ros.cli.args import scenario_from_args
    from test_replay import params_with
    path, _, demand = demand_file
    argv = ['--prices', str(path), '--steps', '6']
    bag = tmp_path / 'bag'
    rc = demo.main(argv + ['--json', '--baselines', 'pgmpc', '--quiet', '--bag', str(bag),
                           '--no-figure'])
    out, err = capsys.readouterr()
    assert rc == 0, err
    record = json.loads(out.strip().splitlines()[-1])
    scenario = scenario_from_args(demo.build_parser().parse_args(argv))
    core = run('pgmpc', scenario)
    ros = record['pgmpc']
    assert ros['source'] == 'ros' and ros['missed'] == 0 and ros['max_violation'] <= 1e-6
    assert math.isclose(ros['cost'], core.total_cost, rel_tol=1e-9, abs_tol=1e-9)
    met = core.inputs[:, 0] + core.inputs[:, 3] + core.inputs[:, 4]
    np.testing.assert_allclose(met, demand[:6], rtol=0, atol=1e-6)
    params = params_with(tmp_path, 'demand.yaml', demand='true')
    assert replay.main([str(bag / 'pgmpc'), '--params-file', str(params)]) == 0
    assert '6 recorded commands agree' in capsys.readouterr().out
    # planned without demand, every forecast of the bag is dropped: nothing to compare
    assert replay.main([str(bag / 'pgmpc')]) == 2
    assert 'no recorded command matches' in capsys.readouterr().err
