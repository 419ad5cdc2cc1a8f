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

"""The model-mismatch study: the plant's rules, the wrappers, the table and the CLI."""

import json

import numpy as np
from pgmpc_ros.cli.mismatch import main
from pgmpc_ros.core.pgmpc import Decision
from pgmpc_ros.energy.mismatch import (COLUMNS, demand_profile, format_mismatch_table,
                                       mismatch_table, MismatchConfig, MismatchPlant,
                                       NoisyForecast)
from pgmpc_ros.energy.model import energy_ocp, EnergyParams
from pgmpc_ros.energy.scenario import default_scenario
import pytest

PARAMS = EnergyParams()
OCP = energy_ocp(PARAMS, N=4)
#: A short episode that starts nearly empty, so the batteries hit their lower bound.
# A nearly empty plant on expensive days (day 3 on of the default profile), when the
# controllers discharge the batteries to the bottom.
_DEFAULT = default_scenario(steps=48)
LOW = _DEFAULT.replace(prices=_DEFAULT.prices[3 * 48:], x0=np.array([100.0, 300.0]))


def test_the_nominal_plant_is_the_model():
    plant = MismatchPlant(PARAMS, PARAMS.eta2, np.full(3, PARAMS.e_ref))
    x, u, w = np.array([1000.0, 5000.0]), np.array([10.0, 5.0, 20.0, 10.0, 20.0]), [2.0]
    assert np.allclose(plant(0, x, u, w), OCP.f(x, u, w), rtol=0, atol=1e-12)
    assert plant.costs == [pytest.approx(2.0 * (10.0 + 5.0 + 20.0))]
    assert plant.violations == 0


def test_the_grid_covers_the_real_demand_and_batteries_do_not_export():
    plant = MismatchPlant(PARAMS, 0.93, np.array([44.0, 30.0]))
    x = np.array([1000.0, 5000.0])
    plant(0, x, np.array([0.0, 0.0, 0.0, 10.0, 30.0]), [1.0])   # demand 44 > 40 commanded
    assert np.allclose(plant.real_inputs[0], [4.0, 0.0, 0.0, 10.0, 30.0])
    x_next = plant(1, x, np.array([0.0, 0.0, 0.0, 10.0, 30.0]), [1.0])  # demand 30 < 40
    assert np.allclose(plant.real_inputs[1], [0.0, 0.0, 0.0, 0.0, 30.0])
    assert x_next[0] == 1000.0 and x_next[1] == pytest.approx(5000.0 - 30.0 / 0.93)
    assert plant.violations == 0


def test_a_drain_below_zero_is_counted_then_cut_off():
    plant = MismatchPlant(PARAMS, 0.93, np.full(1, 40.0))
    x = np.array([1000.0, 20.0])
    u = np.array([21.0, 0.0, 0.0, 0.0, 19.0])     # the model (0.95) empties x2 exactly
    assert OCP.f(x, u, [1.0])[1] == pytest.approx(0.0, abs=1e-12)
    x_next = plant(0, x, u, [1.0])
    assert plant.violations == 1 and plant.worst_violation == pytest.approx(19 / 0.93 - 20)
    assert x_next[1] == 0.0
    real = plant.real_inputs[0]
    assert real[4] == pytest.approx(20.0 * 0.93) and real[0] + real[3] + real[4] == 40.0


def test_noisy_forecast_keeps_the_current_price_and_is_seeded():
    class Echo:
        name = 'echo'

        def reset(self):
            pass

        def step(self, x, w):
            return Decision(u=np.asarray(w, float).ravel(), level=0, status='', solve_s=0.0)

    w = np.linspace(1.0, 2.0, 6).reshape(-1, 1)
    first = NoisyForecast(Echo(), 0.1, seed=3)
    a = [first.step(None, w).u for _ in range(2)]
    first.reset()
    b = first.step(None, w).u
    assert a[0][0] == w[0, 0] and not np.allclose(a[0][1:], w[1:, 0])
    assert not np.allclose(a[0], a[1]) and np.array_equal(a[0], b)
    assert np.array_equal(NoisyForecast(Echo(), 0.0, 3).step(None, w).u, w[:, 0])


def test_demand_profile_is_seeded_and_within_the_band():
    d = demand_profile(PARAMS, 500, 0.1, seed=1)
    assert np.array_equal(d, demand_profile(PARAMS, 500, 0.1, seed=1))
    assert np.all(np.abs(d / PARAMS.e_ref - 1.0) <= 0.1) and np.std(d) > 1.0


def test_the_safety_margin_keeps_a_nearly_empty_plant_within_its_bounds():
    rows = mismatch_table(LOW, MismatchConfig(), controllers=('pgmpc', 'mpc', 'policy'))
    assert [r['controller'] for r in rows] == ['pgmpc', 'mpc', 'policy']
    for row in rows:
        assert set(COLUMNS) <= set(row)
        assert row['violations'] == 0 and row['nominal_violations'] == 0, row
        assert np.isfinite(row['nominal_cost']) and np.isfinite(row['mismatched_cost'])
    mpc = rows[1]
    assert mpc['interventions'] >= 1 and mpc['actions'].get('blended', 0) >= 1
    assert rows[0]['recentres'] is not None and rows[1]['recentres'] is None
    text = format_mismatch_table(rows)
    assert text.splitlines()[0].split()[:3] == ['controller', 'nominal', 'cost']


def test_without_the_margin_the_plant_counts_the_violations():
    rows = mismatch_table(LOW, MismatchConfig(eta2_margin=0.0), controllers=('mpc',))
    assert rows[0]['violations'] >= 1 and rows[0]['worst_violation'] > 1e-3


def test_cli_prints_the_table_and_json(capsys):
    assert main(['--steps', '24', '--controllers', 'policy,pgmpc', '--seed', '5',
                 '--json']) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out[0].startswith('plant: eta2 0.93') and 'controller' in out[1]
    record = json.loads(out[-1], parse_constant=lambda name: pytest.fail(f'{name} in JSON'))
    assert record['steps'] == 24 and record['config']['seed'] == 5
    assert [r['controller'] for r in record['rows']] == ['pgmpc', 'policy']
    assert all(r['violations'] == 0 for r in record['rows'])


@pytest.mark.parametrize('argv, word', [
    (['--eta2-plant', '0'], '--eta2-plant'), (['--demand-noise', 'nan'], 'finite'),
    (['--price-noise', '1.5'], '--price-noise'), (['--controllers', 'optimum'], 'comma list'),
    (['--steps', '0'], '--steps'), (['--steps', '100000'], 'rows'), (['--bogus'], 'bogus'),
    (['--seed', '-1'], '--seed must be an integer >= 0')])
def test_cli_rejects_bad_flags_in_one_line(capsys, argv, word):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith('pgmpc_mismatch: error:') and word in err and err.count('\n') == 1


@pytest.mark.parametrize('margin', [0.0, 0.03])
def test_pgmpc_node_with_eta2_margin_sends_only_commands_the_real_plant_accepts(
        ros_isolated, tmp_path, margin):
    """
    Through ROS, a margin of 0.03 on eta2 keeps every command acceptable to the real plant.

    The plant's large battery has eta2 = 0.93, the controller's model 0.95 (standard MPC,
    which runs a battery empty first). Without a margin the plant rejects some commands
    (they would take x2 below 0); with ``eta2_margin: 0.03`` none.
    """
    from fault_harness import run_loop

    steps = 260     # the first command the real battery cannot give comes at step 241
    loop = run_loop(tmp_path / 'bag', steps,
                    pgmpc={'controller': 'mpc', 'eta2_margin': margin},
                    plant={'eta2': 0.93, 'command_timeout': 5.0})
    run, node = loop.run, loop.pgmpc
    assert run.missed == 0 and node.steps_done == steps
    if margin == 0.0:
        assert run.rejected['state'] >= 1
        assert node.safety_counts['passed'] == steps
    else:
        assert sum(run.rejected.values()) == 0
        assert node.safety_counts['blended'] + node.safety_counts['fallback'] >= 1
    assert np.all(run.states >= -1e-6)
