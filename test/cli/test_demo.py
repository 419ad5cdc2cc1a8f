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

"""``pgmpc_demo``: a short run with ``--json``, ``--bag`` (bags and Figure 1), bad flags."""

import json
import math

from matplotlib.image import imread
import numpy as np
from pgmpc_ros import bags, interface
from pgmpc_ros.cli import demo
from pgmpc_ros.core.closed_loop import full_horizon_optimum
from pgmpc_ros.energy.runs import run
from pgmpc_ros.energy.scenario import default_scenario
from pgmpc_ros.solvers.factory import optimum_solver
import pytest
from test_plot import count_panels, PNG_MAGIC


def test_demo_json_matches_core(ros_isolated, capsys):
    assert demo.main(['--steps', '48', '--json', '--baselines', 'pgmpc,policy']) == 0
    captured = capsys.readouterr()
    assert captured.err == ''  # stderr is not a terminal: no progress bar
    out = captured.out.strip().splitlines()
    record = json.loads(out[-1])
    assert set(record) == {'pgmpc', 'policy'}
    for row in record.values():
        assert {'cost', 'max_violation', 'solve_ms_p50', 'wall_s'} <= set(row)
    core = run('pgmpc', default_scenario(steps=48))
    assert math.isclose(record['pgmpc']['cost'], core.total_cost, rel_tol=1e-6)
    assert record['pgmpc']['source'] == 'ros' and record['pgmpc']['missed'] == 0
    assert record['pgmpc']['rel_diff'] <= 1e-6
    assert record['pgmpc']['max_violation'] <= 1e-6
    assert record['policy']['cost'] == run('policy', default_scenario(steps=48)).total_cost
    assert any(line.startswith('pgmpc (ROS)') for line in out)


def test_run_demo_records_a_bag(ros_isolated, tmp_path):
    scenario = default_scenario(steps=12)
    bag_dir = tmp_path / 'bag'
    reported = []
    result = demo.run_demo(scenario, bag_dir=bag_dir, progress=reported.append)
    assert result['steps'] == 12 and result['bag_dir'] == str(bag_dir)
    assert reported == list(range(12))   # the progress hook: once per step, in order
    recorded = bags.read_run(bag_dir)
    np.testing.assert_array_equal(recorded.state_steps, np.arange(13))
    np.testing.assert_array_equal(recorded.x, result['states'])
    np.testing.assert_array_equal(recorded.command_steps, np.arange(12))
    np.testing.assert_array_equal(recorded.u, result['inputs'])
    assert recorded.total_cost == result['cost']
    topics = bags.read_topics(bag_dir, [interface.DIAGNOSTICS])
    assert topics[interface.DIAGNOSTICS].steps.size == 12


@pytest.mark.parametrize('argv, text', [
    (['--steps', 'many'], 'steps'),
    (['--steps', '100000'], 'steps + N'),
    (['--x0', '1,2,3'], 'x0'),
    (['--x0', '5000,0'], 'outside the battery bounds'),
    (['--controller', 'lqr'], 'controller'),
    (['--baselines', 'best'], 'baselines'),
    (['--prices', '/nonexistent/prices.csv'], 'not found'),
    (['--unknown-flag'], 'unrecognized'),
])
def test_bad_flags_give_one_line_and_exit_2(ros_isolated, capsys, argv, text):
    assert demo.main(argv) == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('pgmpc_demo: error:') and text in err[0]
    assert captured.out == ''


def test_existing_bag_directory_is_refused(ros_isolated, capsys, tmp_path):
    assert demo.main(['--steps', '4', '--bag', str(tmp_path)]) == 2
    assert 'already exists' in capsys.readouterr().err


def test_bag_dir_gets_a_bag_per_ros_controller_and_figure1(ros_isolated, capsys, tmp_path,
                                                           monkeypatch):
    figures = []
    write_figure = demo.write_figure
    monkeypatch.setattr(demo, 'write_figure',
                        lambda *a, **k: figures.append(write_figure(*a, **k)) or figures[-1])
    root = tmp_path / 'out'
    # Empty batteries: every controller pays, so the panel titles carry real costs.
    assert demo.main(['--steps', '48', '--x0', '0,0', '--bag', str(root),
                      '--baselines', 'optimum,mpc', '--json']) == 0
    captured = capsys.readouterr()
    assert captured.err == ''
    assert sorted(p.name for p in root.iterdir()) == ['figure1.png', 'mpc', 'pgmpc', 'policy']
    png = root / demo.FIGURE_NAME
    assert png.read_bytes()[:8] == PNG_MAGIC
    assert count_panels(imread(png)) == 5
    (fig,) = figures
    assert len(fig.axes) == 5
    titles = [ax.get_title(loc='left') for ax in fig.axes[1:]]
    assert [t.split(':')[0] for t in titles] == [
        'Standard MPC', 'Rule-based policy', 'PG-MPC', 'Full-horizon optimum']
    # Each controller panel is its ROS run's bag; the optimum is the core's.
    scenario = default_scenario(steps=48).replace(x0=np.array([0.0, 0.0]))
    optimum = full_horizon_optimum(scenario.ocp, scenario.x0, scenario.w, 48,
                                   optimum_solver).total_cost
    for title, name in zip(titles, ('mpc', 'policy', 'pgmpc')):
        recorded = bags.read_run(root / name)
        assert recorded.label == name and recorded.state_steps.size == 49
        assert math.isclose(recorded.total_cost, run(name, scenario).total_cost, rel_tol=1e-6)
        assert f'total cost {recorded.total_cost:,.0f} (' in title
    assert f'total cost {optimum:,.0f}' in titles[-1]
    out = captured.out.strip().splitlines()
    assert out[-2] == f'figure: {png}' and out[-6:-2] == titles
    assert [line.split()[0] for line in out[2:7]] == ['pgmpc', 'mpc', 'policy', 'optimum',
                                                      'mpc']
    record = json.loads(out[-1])
    assert list(record) == ['pgmpc', 'optimum', 'mpc'] and record['pgmpc']['source'] == 'ros'


def test_no_figure_records_the_one_run(ros_isolated, capsys, tmp_path):
    root = tmp_path / 'out'
    assert demo.main(['--steps', '6', '--bag', str(root), '--no-figure', '--controller',
                      'policy', '--baselines', 'none', '--quiet']) == 0
    assert sorted(p.name for p in root.iterdir()) == ['policy']
    assert bags.read_run(root / 'policy').command_steps.size == 6
    out = capsys.readouterr().out.splitlines()
    assert out[-1] == f'bags: {root / "policy"}'
    assert not any(line.startswith('figure:') for line in out)


def test_demo_on_a_market_file_with_day_ahead_forecasts_matches_core(ros_isolated, capsys,
                                                                     tmp_path):
    rows = ''.join(f'2024-01-0{1 + h // 24}T{h % 24:02d}:00:00+01:00,'
                   f'{(1 + h // 24) * (h % 24) * 12.0 - 60.0}\n' for h in range(96))
    prices = tmp_path / 'hours.csv'
    prices.write_text('timestamp,price_eur_per_mwh\n' + rows)
    argv = ['--prices', str(prices), '--price-scale', '0.01', '--start',
            '2024-01-02T09:00:00+01:00', '--forecast', 'day-ahead', '--steps', '24']
    assert demo.main(argv + ['--json', '--baselines', 'pgmpc']) == 0
    record = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    from pgmpc_ros.cli.args import scenario_from_args
    scenario = scenario_from_args(demo.build_parser().parse_args(argv))
    assert scenario.forecast == 'day_ahead' and scenario.prices.min() < 0.0
    core = run('pgmpc', scenario)
    assert record['pgmpc']['source'] == 'ros' and record['pgmpc']['missed'] == 0
    assert math.isclose(record['pgmpc']['cost'], core.total_cost, rel_tol=1e-6, abs_tol=1e-9)


def test_a_bag_of_a_market_run_counts_steps_from_its_first_step(ros_isolated, tmp_path):
    from pgmpc_ros.energy.prices import parse_instant
    from pgmpc_ros.energy.scenario import Scenario
    start = parse_instant('2023-03-01T00:00:00+01:00')
    scenario = Scenario(prices=np.linspace(-0.2, 3.0, 40), x0=[1200.0, 6720.0], steps=8,
                        N=12, start=start, forecast='day_ahead')
    bag_dir = tmp_path / 'bag'
    result = demo.run_demo(scenario, bag_dir=bag_dir)
    assert bags.bag_origin_s(bag_dir) == int(start.timestamp())
    recorded = bags.read_run(bag_dir)
    np.testing.assert_array_equal(recorded.state_steps, np.arange(9))
    np.testing.assert_array_equal(recorded.command_steps, np.arange(8))
    np.testing.assert_array_equal(recorded.u, result['inputs'])
