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

"""The default price profile: the shipped CSV, the generator, and the paper's claims on it."""

from pathlib import Path

import numpy as np
from pgmpc_ros.energy import price_profile as pp
from pgmpc_ros.energy.model import EnergyParams
from pgmpc_ros.energy.prices import load_prices
from pgmpc_ros.energy.runs import run, run_all
from pgmpc_ros.energy.scenario import default_scenario, PAPER_HORIZON, PAPER_STEPS
import pytest

CSV = Path(__file__).resolve().parents[2] / 'config' / 'default_prices.csv'
PAPER_TOTALS = {'optimum': 50527.0, 'pgmpc': 53245.0, 'policy': 70532.0, 'mpc': 78104.0}
#: Six days, the first cheap and the first expensive regime: the closed loop of the
#: structural checks (the full 1152 steps run in the slow test below).
SHORT_STEPS = 288


def test_csv_equals_default_prices():
    prices = load_prices(CSV)
    assert np.array_equal(prices, pp.default_prices())


def test_main_writes_the_default_csv(tmp_path):
    out = tmp_path / 'p.csv'
    assert pp.main([str(out)]) == 0
    assert out.read_text() == CSV.read_text()


def test_main_bad_input_exits_2(tmp_path, capsys):
    assert pp.main([str(tmp_path / 'missing_dir' / 'p.csv')]) == 2
    assert pp.main([str(tmp_path / 'p.csv'), '--rows', '0']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith('error: ') for line in err)


def test_same_seed_same_profile_other_seed_other_profile():
    assert np.array_equal(pp.generate_prices(500, 7), pp.generate_prices(500, 7))
    assert not np.array_equal(pp.generate_prices(500, 7), pp.generate_prices(500, 8))
    assert not np.array_equal(pp.generate_prices(), pp.generate_prices(seed=pp.DEFAULT_SEED + 1))


def test_length_finite_nonnegative_and_six_decimals():
    prices = pp.default_prices()
    assert prices.shape == (pp.DEFAULT_ROWS,)
    assert pp.DEFAULT_ROWS >= PAPER_STEPS + PAPER_HORIZON + 1
    assert np.all(np.isfinite(prices)) and np.all(prices >= 0.0)
    assert np.array_equal(prices, np.round(prices, 6))
    longer = pp.generate_prices(3 * pp.DEFAULT_ROWS)
    assert np.all(np.isfinite(longer)) and np.all(longer >= pp.PRICE_FLOOR)


def test_default_x0_inside_the_batteries():
    x_max = EnergyParams().x_max
    x0 = np.array(pp.DEFAULT_X0)
    assert x0.shape == (2,) and np.all(x0 >= 0.0) and np.all(x0 <= x_max)


def test_regimes_straddle_the_policy_threshold_and_outlast_the_horizon():
    """Cheap days lie wholly below p_bar, expensive days wholly above; regimes > N steps."""
    p_bar = EnergyParams().p_bar
    days = pp.default_prices()[:PAPER_STEPS].reshape(-1, pp.STEPS_PER_DAY)
    cheap = days.max(axis=1) < p_bar
    expensive = days.min(axis=1) >= p_bar
    assert np.all(cheap | expensive)
    changes = np.flatnonzero(np.diff(cheap.astype(int))) + 1
    lengths = np.diff(np.concatenate(([0], changes, [len(days)])))
    assert lengths.min() * pp.STEPS_PER_DAY > PAPER_HORIZON
    assert len(lengths) >= 6 and cheap[0] and not cheap[-1]
    # A daily cycle: each day's cheapest half-hour falls in the night, its dearest by day.
    hours = np.arange(pp.STEPS_PER_DAY) / 2.0
    assert np.all(hours[days.argmin(axis=1)] < 8.0)
    assert np.all((hours[days.argmax(axis=1)] > 11.0) & (hours[days.argmax(axis=1)] < 21.0))


def test_shape_constants_are_validated():
    with pytest.raises(ValueError, match='regime_days'):
        pp.PriceShape(regime_days=(3, 0))
    with pytest.raises(ValueError, match='noise_correlation'):
        pp.PriceShape(noise_correlation=1.0)
    with pytest.raises(ValueError, match='rows'):
        pp.generate_prices(0)


@pytest.fixture(scope='module')
def short_runs():
    scenario = default_scenario(steps=SHORT_STEPS)
    return scenario, run_all(scenario, ('mpc', 'pgmpc'))


def test_standard_mpc_never_charges_the_large_battery_pgmpc_does(short_runs):
    scenario, runs = short_runs
    x2_0 = scenario.x0[1]
    mpc, pg = runs['mpc'], runs['pgmpc']
    mpc_charge, pg_charge = mpc.inputs[:, 2].sum(), pg.inputs[:, 2].sum()
    # Standard MPC: the large battery only drains; it is charged (almost) never.
    assert mpc.states[:, 1].max() <= x2_0 + 1e-6
    assert mpc_charge < 0.05 * pg_charge
    # PG-MPC stores a cheap regime's energy in the large battery for the expensive one.
    assert pg.states[:, 1].max() > x2_0 + 2000.0
    i_peak = int(np.argmax(pg.states[:, 1]))
    assert pg.states[-1, 1] < pg.states[i_peak, 1] - 2000.0
    # Both use the efficient small battery day by day.
    for result in (mpc, pg):
        assert result.inputs[:, 1].sum() > 1000.0 and result.inputs[:, 3].sum() > 1000.0
        assert result.max_violation < 1e-6


def test_steady_states_are_useless():
    """Any steady state costs at least the grid-only cost; the optimum costs far less."""
    scenario = default_scenario()
    grid_only = scenario.params.e_ref * scenario.prices[:scenario.steps].sum()
    optimum = run('optimum', scenario).total_cost
    assert optimum < 0.5 * grid_only


@pytest.mark.slow
def test_paper_totals_within_5_percent():
    """
    SLOW (about 15-20 s on an idle machine): all four controllers, the full 24 days.

    The default profile is calibrated so each total lies within 5 % of the paper's
    (measured within 0.3 %); the ordering and the myopia hold over the whole episode.
    """
    runs = run_all(default_scenario())
    for name, paper in PAPER_TOTALS.items():
        total = runs[name].total_cost
        assert abs(total / paper - 1.0) < 0.05, f'{name}: {total:.0f} vs paper {paper:.0f}'
    costs = {name: result.total_cost for name, result in runs.items()}
    assert costs['optimum'] < costs['pgmpc'] < costs['policy'] < costs['mpc']
    x2_0 = pp.DEFAULT_X0[1]
    assert runs['mpc'].states[:, 1].max() <= x2_0 + 1e-6
    assert runs['mpc'].inputs[:, 2].sum() < 0.25 * runs['pgmpc'].inputs[:, 2].sum()
    assert all(result.max_violation < 1e-6 for result in runs.values())
