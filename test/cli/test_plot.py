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

"""Figure 1 (from core runs and from bags), the sweep heatmaps and ``pgmpc_plot``."""

from matplotlib.image import imread
import numpy as np
from pgmpc_ros import interface
from pgmpc_ros.cli.plot import main
from pgmpc_ros.core.closed_loop import full_horizon_optimum
from pgmpc_ros.energy.runs import run_all
from pgmpc_ros.energy.scenario import default_scenario
from pgmpc_ros.plotting import (controller_from_name, figure1, figure1_from_bags, FIGURE1_ORDER,
                                sweep_heatmaps, trajectories_from_bag)
from pgmpc_ros.solvers.factory import optimum_solver
import pytest

PNG_MAGIC = b'\x89PNG\r\n\x1a\n'
STEPS = 48


@pytest.fixture(scope='module')
def scenario():
    # Empty batteries: every controller pays, so the titles carry non-trivial costs.
    return default_scenario(steps=STEPS).replace(x0=np.array([0.0, 0.0]))


@pytest.fixture(scope='module')
def results(scenario):
    return run_all(scenario)


def count_panels(image) -> int:
    """
    Count the stacked panels of a Figure 1 image from its pixels.

    The panels share their left spine's column, the column with the most black pixels;
    down it, each panel is one black run (the gaps between are the panel titles).
    """
    dark = (np.asarray(image)[..., :3] < 0.35).all(axis=2)
    column = dark[:, int(np.argmax(dark.sum(axis=0)))]
    edges = np.flatnonzero(np.diff(np.concatenate([[0], column.astype(int), [0]])))
    lengths = edges[1::2] - edges[::2]
    return int(np.count_nonzero(lengths >= 0.05 * column.size))


def assert_png(path, fig, panels=None):
    """Check magic bytes, that the pixel size is the figure's times its dpi, and the panels."""
    assert path.read_bytes()[:8] == PNG_MAGIC
    image = imread(path)
    width, height = fig.get_size_inches() * fig.dpi
    assert image.shape[:2] == (round(height), round(width))
    assert image.shape[2] in (3, 4)
    # Not a blank canvas: dark (lines, text) and white (background) pixels both occur.
    grey = image[..., :3].mean(axis=2)
    assert grey.min() < 0.2 and grey.max() > 0.95
    if panels is not None:
        assert count_panels(image) == panels


def test_figure1_has_price_panel_and_four_titled_controller_panels(tmp_path, scenario,
                                                                   results):
    path = tmp_path / 'figure1.png'
    fig = figure1(scenario.prices, results, path)
    assert_png(path, fig, panels=5)
    assert len(fig.axes) == 5
    assert 'price' in fig.axes[0].get_ylabel()
    titles = [ax.get_title(loc='left') for ax in fig.axes[1:]]
    starts = ['Standard MPC', 'Rule-based policy', 'PG-MPC', 'Full-horizon optimum']
    assert [t.split(':')[0] for t in titles] == starts
    optimum = results['optimum'].total_cost
    assert optimum > 100.0
    for title, name in zip(titles, FIGURE1_ORDER):
        cost = results[name].total_cost
        assert f'total cost {cost:,.0f}' in title
        if name != 'optimum':
            assert f'{100 * (cost / optimum - 1):+.1f}% vs optimum' in title
    # The panels draw the normalised states 100 x1 / 2400 and 100 x2 / 33600 over days.
    pg_ax = fig.axes[3]
    x1_line, x2_line = pg_ax.get_lines()[:2]
    states = results['pgmpc'].states
    np.testing.assert_allclose(x1_line.get_ydata(), 100 * states[:, 0] / 2400)
    np.testing.assert_allclose(x2_line.get_ydata(), 100 * states[:, 1] / 33600)
    np.testing.assert_allclose(x1_line.get_xdata()[-1], STEPS / 48)
    # p(k) holds over step k: the price line covers the whole episode, last step included.
    price_line = fig.axes[0].get_lines()[0]
    np.testing.assert_allclose(price_line.get_ydata()[:STEPS], scenario.prices[:STEPS])
    np.testing.assert_allclose(price_line.get_xdata()[[0, -1]], [0.0, STEPS / 48])
    assert fig.axes[-1].get_xlabel() == 'time [days]'
    assert len(fig.legends) == 1
    assert len(fig.legends[0].get_texts()) == 4


def test_figure1_orders_panels_as_the_paper_and_accepts_tuples(tmp_path):
    x = np.linspace(0.0, 1200.0, 11)
    runs = {'optimum': (x, 10 * x, 10.0), 'pgmpc': (x, 10 * x, 12.0),
            'policy': (x, 10 * x, 20.0)}
    fig = figure1(np.ones(10), runs, tmp_path / 'f.png', p_bar=None)
    assert_png(tmp_path / 'f.png', fig, panels=4)
    assert len(fig.axes) == 4
    assert [ax.get_title(loc='left') for ax in fig.axes[1:]] == [
        'Rule-based policy: total cost 20 (+100.0% vs optimum)',
        'PG-MPC: total cost 12 (+20.0% vs optimum)',
        'Full-horizon optimum: total cost 10']
    with pytest.raises(ValueError):
        figure1(np.ones(10), {}, None)
    with pytest.raises(ValueError, match='prices'):
        figure1(np.ones(3), runs, None)


@pytest.mark.parametrize('name, expected', [
    ('bags/pgmpc', 'pgmpc'), ('run_pg_mpc_0', 'pgmpc'), ('demo-mpc/', 'mpc'),
    ('standard_run', 'mpc'), ('rule_policy.bag', 'policy'), ('optimum', 'optimum'),
    ('opt_24d', 'optimum'), ('bag_2026', None), ('pgmpcx', None)])
def test_controller_is_told_from_the_bag_name(name, expected):
    assert controller_from_name(name) == expected


def write_run_bag(path, states, prices, command=None, cumulative_cost=None, label=''):
    """Write a bag as the nodes do: state, price forecast, command and plant cost by step."""
    from pgmpc_ros.bags import BagWriter, typestore
    ts = typestore()
    joint, header, time_ = (ts.types[t] for t in (
        'sensor_msgs/msg/JointState', 'std_msgs/msg/Header', 'builtin_interfaces/msg/Time'))
    f64 = ts.types['std_msgs/msg/Float64']
    dt = 1800.0

    def stamped(k, names, values):
        sec, nsec = interface.stamp_of_step(k, dt)
        return joint(header=header(stamp=time_(sec=sec, nanosec=nsec), frame_id=''),
                     name=names, position=np.asarray(values, float),
                     velocity=np.zeros(0), effort=np.zeros(0))

    with BagWriter(path, dt_s=dt, label=label) as bag:
        for topic in (interface.STATE, interface.PRICE_FORECAST, interface.COMMAND,
                      interface.PLANT_COST):
            bag.add_topic(topic, interface.TOPIC_TYPES[topic])
        for k, x in enumerate(states):
            t_ns = int(k * dt * 1e9)
            bag.write_msg(interface.STATE, t_ns, stamped(k, interface.STATE_NAMES, x))
            if k < len(prices):
                bag.write_msg(interface.PRICE_FORECAST, t_ns,
                              stamped(k, [], prices[k:k + 49]))
            if command is not None and k < len(command):
                bag.write_msg(interface.COMMAND, t_ns,
                              stamped(k, interface.INPUT_NAMES, command[k]))
            if cumulative_cost is not None and 0 < k:
                bag.write_msg(interface.PLANT_COST, t_ns, f64(data=cumulative_cost[k - 1]))


def test_figure_from_bags_reads_states_prices_costs_and_adds_the_optimum(tmp_path, scenario,
                                                                         results):
    prices = scenario.prices[:STEPS + 48]
    for name in ('mpc', 'policy'):
        res = results[name]
        write_run_bag(tmp_path / f'run_{name}', res.states, prices,
                      cumulative_cost=np.cumsum(res.stage_costs))
    # PG-MPC's bag has no cost topic (cost from commands) and records its label.
    pg = results['pgmpc']
    write_run_bag(tmp_path / 'third', pg.states, prices, command=pg.inputs, label='pgmpc')

    run = trajectories_from_bag(tmp_path / 'third')
    assert run.name == 'pgmpc' and run.dt_s == 1800.0
    np.testing.assert_allclose(run.trajectory.x2, pg.states[:, 1])
    np.testing.assert_allclose(run.prices, scenario.prices[:STEPS])
    assert run.trajectory.total_cost == pytest.approx(pg.total_cost, rel=1e-9)

    path = tmp_path / 'fig.png'
    fig = figure1_from_bags([tmp_path / 'run_mpc', tmp_path / 'run_policy',
                             tmp_path / 'third'], path)
    assert_png(path, fig, panels=5)
    assert len(fig.axes) == 5
    titles = [ax.get_title(loc='left') for ax in fig.axes[1:]]
    for title, name in zip(titles, FIGURE1_ORDER):
        assert f'total cost {results[name].total_cost:,.0f}' in title
    expected = full_horizon_optimum(scenario.ocp, scenario.x0, scenario.w, STEPS,
                                    optimum_solver).total_cost
    assert f'total cost {expected:,.0f}' in titles[-1]

    # NAME=BAG overrides the name; two bags of one controller are an error.
    fig = figure1_from_bags([f'optimum={tmp_path / "run_mpc"}'], tmp_path / 'g.png')
    assert [ax.get_title(loc='left').split(':')[0] for ax in fig.axes[1:]] == [
        'Full-horizon optimum']
    with pytest.raises(ValueError, match='two bags'):
        figure1_from_bags([tmp_path / 'run_mpc', f'mpc={tmp_path / "third"}'], None)
    write_run_bag(tmp_path / 'other' / 'bag_0', pg.states, prices)
    with pytest.raises(ValueError, match='cannot tell the controller'):
        figure1_from_bags([tmp_path / 'other' / 'bag_0'], None)
    # pgmpc_demo: its ROS run's bag plus the core baselines it ran anyway.
    fig = figure1_from_bags([tmp_path / 'third'], None, extra_runs={
        name: results[name] for name in ('mpc', 'policy', 'pgmpc')})
    titles = [ax.get_title(loc='left') for ax in fig.axes[1:]]
    assert [t.split(':')[0] for t in titles] == [
        'Standard MPC', 'Rule-based policy', 'PG-MPC', 'Full-horizon optimum']
    assert f'total cost {expected:,.0f}' in titles[-1]
    # A directory holding one bag per controller.
    fig = figure1_from_bags([tmp_path], None, add_optimum=False)
    assert [ax.get_title(loc='left').split(':')[0] for ax in fig.axes[1:]] == [
        'Standard MPC', 'Rule-based policy', 'PG-MPC']


def test_cli_from_core_writes_the_figure(tmp_path, capsys):
    out = tmp_path / 'figure1.png'
    assert main(['--from-core', '--steps', '24', '--x0', '0,0', '-o', str(out)]) == 0
    stdout, err = capsys.readouterr()
    assert err == ''  # not a terminal: no progress bar
    assert out.read_bytes()[:8] == PNG_MAGIC
    assert count_panels(imread(out)) == 5
    lines = stdout.splitlines()
    assert [line.split(':')[0] for line in lines[:4]] == [
        'Standard MPC', 'Rule-based policy', 'PG-MPC', 'Full-horizon optimum']
    assert lines[-1] == f'wrote {out}'


@pytest.mark.parametrize('argv, words', [
    (['-o', 'x.png'], 'at least one BAG'),
    (['--from-core', '-o', 'x.txt'], '-o must end in'),
    (['--from-core', 'bag', '-o', 'x.png'], 'not both'),
    (['--from-core', '--x0', '1,2,3', '-o', 'x.png'], '--x0'),
    (['--from-core', '--steps', '5000', '-o', 'x.png'], 'price profile has'),
    (['--from-core', '-o', '/nonexistent/dir/x.png'], 'does not exist'),
    (['no_such_bag_mpc', '-o', 'x.png'], 'bag not found: no_such_bag_mpc'),
    (['mystery', '-o', 'x.png'], 'mystery holds no bag'),
    (['mpc=mystery', '-o', 'x.png'], 'no .mcap or .db3'),
    (['--bogus', '-o', 'x.png'], 'unrecognized'),
])
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch, argv, words):
    monkeypatch.chdir(tmp_path)
    (tmp_path / 'mystery').mkdir()
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == ''
    assert err.count('\n') == 1 and err.startswith('pgmpc_plot: error: ')
    assert words in err
    assert not (tmp_path / 'x.png').exists()


def test_heatmaps_mark_every_d_zero_cell_and_the_pick(tmp_path):
    taus, rhos = [0.0, 840.0, 1680.0], [0.5, 1.5]
    cost = np.array([[900.0, 900.0], [700.0, np.nan], [650.0, 800.0]])
    pct = 100 * (cost / 600.0 - 1)
    d_zero = np.array([[True, True], [False, True], [False, True]])
    path = tmp_path / 'sweep.png'
    fig = sweep_heatmaps(taus, rhos, cost, pct, d_zero, path, chosen=(2, 0), lipschitz=1.0)
    assert_png(path, fig)
    heat = fig.axes[:2]
    assert [ax.get_title() for ax in heat] == ['Total cost', '% above full-horizon optimum']
    assert len(fig.axes) == 4  # two heatmaps and their colour bars
    for ax in heat:
        hatched = [p for p in ax.patches if p.get_hatch()]
        assert len(hatched) == d_zero.sum()
        assert {(round(p.get_x() + 0.5), round(p.get_y() + 0.5)) for p in hatched} == {
            (j, i) for i, j in zip(*np.nonzero(d_zero))}
        outlined = [p for p in ax.patches if not p.get_hatch()]
        assert [(p.get_x() + 0.5, p.get_y() + 0.5) for p in outlined] == [(0.0, 2.0)]
        texts = [t.get_text() for t in ax.texts]
        assert len(texts) == 5  # the NaN cell is left blank
    assert '650' in [t.get_text() for t in heat[0].texts]
    assert '\u03c1 \u2265 L = 1)' in fig.legends[0].get_texts()[0].get_text()
    with pytest.raises(ValueError, match='shape'):
        sweep_heatmaps(taus, rhos, cost[:2], pct, d_zero)
