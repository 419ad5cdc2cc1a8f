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

"""``python -m pgmpc_ros.cli.theory`` takes its guide policy from ``--params-file``."""

import dataclasses
import math
from pathlib import Path
import re

import numpy as np
from pgmpc_ros.cli import theory
from pgmpc_ros.core.theory import lipschitz_estimate, tail_end
from pgmpc_ros.energy.model import energy_ocp, EnergyParams, RulePolicy
import pytest

EXCERPT = Path(__file__).resolve().parents[2] / 'config' / 'be_day_ahead_excerpt.csv'
#: Three days of January 2023 (negative prices in the first hours); with the paper's
#: p_bar = 2 EUR/kWh above every price the fixed rule always charges, a trailing quantile
#: of the last 12 hours charges below it and discharges above it.
PERIOD = ['--start', '2023-01-01T00:00:00+01:00', '--end', '2023-01-04T00:00:00+01:00']
WINDOW, QUANTILE = 24, 0.4
FIXED = '/**/pgmpc_node:\n  ros__parameters:\n    p_bar: 2.0\n'
TRAILING = FIXED + (f'    p_bar_mode: trailing_quantile\n    p_bar_window: {WINDOW}\n'
                    f'    p_bar_quantile: {QUANTILE}\n')
STEPS, HORIZON, GAMMA, PAIRS = 40, 12, 0.97, 60


@pytest.fixture
def params_files(tmp_path):
    out = {}
    for name, text in (('fixed', FIXED), ('trailing_quantile', TRAILING)):
        out[name] = tmp_path / f'{name}.yaml'
        out[name].write_text(text)
    return out


def run_theory(capsys, prices, params_file, scale='0.001', period=()):
    argv = ['--prices', str(prices), '--price-scale', scale, *period,
            '--params-file', str(params_file), '--steps', str(STEPS), '--horizon',
            str(HORIZON), '--pairs', str(PAIRS), '--gamma', str(GAMMA)]
    assert theory.main(argv) == 0
    out = capsys.readouterr().out
    figures = {
        'guide': re.search(r'^guide: (\S+)', out, re.M).group(1),
        'L': float(re.search(r'^L_sampled=([0-9.]+)', out, re.M).group(1)),
        'step': int(re.search(r'at step (\d+),', out).group(1)),
        'bound': float(re.search(r'L <= ([0-9.]+)$', out, re.M).group(1)),
    }
    return figures, out


def trailing_thresholds(prices, k_max):
    """
    Return, for the states of each step j, p_bar(j - N) (p_bar(0) for j < N), written out.

    p_bar(k) = q-quantile of p(max(0, k - W + 1)..k); the states of step j are the terminal
    states of the solve at step k = j - N, whose threshold is p_bar(k).
    """
    return [float(np.quantile(prices[max(0, k - WINDOW + 1):k + 1], QUANTILE))
            for k in (max(0, j - HORIZON) for j in range(k_max + 1))]


def direct_bound(params, prices, thresholds, end):
    """Return max_k max_j gamma^j c_{p_bar(k)}(p(k + j)), a double loop over the sum."""
    best = 0.0
    for k, p_bar in enumerate(thresholds):
        for j in range(end - k):
            p = prices[k + j]
            c = abs(p) / params.eta2 if p < p_bar else params.eta2 * abs(p)
            best = max(best, GAMMA ** j * c)
    return best


def excerpt_prices():
    """Return the scaled half-hour prices of PERIOD (each hour of the excerpt held twice)."""
    rows = EXCERPT.read_text().splitlines()[1:]
    hours = [float(r.split(',')[1]) * 0.001 for r in rows[:72]]
    return np.repeat(hours, 2)


def test_trailing_guide_figures_are_those_of_each_steps_threshold(capsys, params_files):
    fixed, _ = run_theory(capsys, EXCERPT, params_files['fixed'], period=PERIOD)
    trailing, out = run_theory(capsys, EXCERPT, params_files['trailing_quantile'],
                               period=PERIOD)
    assert (fixed['guide'], trailing['guide']) == ('fixed', 'trailing_quantile')
    assert trailing['bound'] != pytest.approx(fixed['bound'], rel=1e-3)
    assert trailing['L'] != pytest.approx(fixed['L'], rel=1e-3)
    # the same figures computed here from the threshold sequence, without the CLI's code
    prices = excerpt_prices()
    assert prices.size == 144 and prices.min() < 0.0
    k_max = STEPS + HORIZON
    end = tail_end(prices.size, STEPS, HORIZON, GAMMA)
    p_bar = trailing_thresholds(prices, k_max)
    assert min(p_bar) < 0.0 and max(p_bar) < 2.0
    params = EnergyParams()
    assert trailing['bound'] == pytest.approx(direct_bound(params, prices, p_bar, end),
                                              abs=1e-6)
    assert fixed['bound'] == pytest.approx(direct_bound(params, prices, [2.0] * (k_max + 1),
                                                        end), abs=1e-6)
    rules = [RulePolicy(dataclasses.replace(params, p_bar=t)) for t in p_bar]
    ocp = energy_ocp(params, N=HORIZON, gamma=GAMMA)
    est = lipschitz_estimate(ocp, rules[0], prices.reshape(-1, 1), n_pairs=PAIRS, seed=0,
                             k_max=k_max, end=end, policy_at=rules.__getitem__)
    assert trailing['L'] == pytest.approx(est.L_sampled, abs=1e-6)
    assert trailing['step'] == est.worst_step
    solve_step = max(0, est.worst_step - HORIZON)
    assert f'with p_bar({solve_step})={p_bar[est.worst_step]:g}' in out


def negative_prices(tmp_path):
    """Write three days of hourly prices, most of the second day negative (EUR/MWh)."""
    path = tmp_path / 'negative.csv'
    rows = ''.join(f'2024-01-0{1 + h // 24}T{h % 24:02d}:00:00+01:00,'
                   f'{60.0 * math.sin(h / 3.0) - (40.0 if 24 <= h < 48 else 0.0)}\n'
                   for h in range(72))
    path.write_text('timestamp,price_eur_per_mwh\n' + rows)
    return path


@pytest.mark.parametrize('guide', ['fixed', 'trailing_quantile'])
@pytest.mark.parametrize('prices', ['excerpt', 'negative'])
def test_sampled_L_stays_below_the_analytic_bound_of_the_guide(capsys, params_files,
                                                               tmp_path, guide, prices):
    if prices == 'excerpt':
        figures, out = run_theory(capsys, EXCERPT, params_files[guide], period=PERIOD)
    else:
        figures, out = run_theory(capsys, negative_prices(tmp_path), params_files[guide],
                                  scale='0.01')
        assert 'cost shift c = 0 ' not in out
    assert figures['guide'] == guide
    assert 0.0 < figures['L'] <= figures['bound'] + 1e-6


def test_bad_guide_in_the_params_file_is_one_line_and_exit_2(capsys, params_files, tmp_path):
    good, _ = run_theory(capsys, EXCERPT, params_files['trailing_quantile'], period=PERIOD)
    assert good['guide'] == 'trailing_quantile'
    bad = tmp_path / 'bad.yaml'
    for line, message in (('p_bar_window: 0', 'p_bar_window must be an integer >= 1'),
                          ('p_bar_quantile: 1.5', 'p_bar_quantile must lie in [0, 1]'),
                          ('p_bar_mode: median', 'p_bar_mode must be one of')):
        key = line.split(':')[0]
        bad.write_text('\n'.join(row if key not in row else f'    {line}'
                                 for row in TRAILING.splitlines()) + '\n')
        argv = ['--prices', str(EXCERPT), '--price-scale', '0.001', *PERIOD,
                '--params-file', str(bad), '--pairs', '3']
        assert theory.main(argv) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and message in err, err


def test_the_horizon_comes_from_the_params_file_unless_given(capsys, tmp_path):
    path = tmp_path / 'site.yaml'
    path.write_text(FIXED + '    horizon: 12\n')
    argv = ['--prices', str(EXCERPT), '--price-scale', '0.001', *PERIOD, '--pairs', '3',
            '--steps', '10', '--params-file', str(path)]
    assert theory.main(argv) == 0
    assert 'steps 0..22 ' in capsys.readouterr().out
    assert theory.main(argv + ['--horizon', '6']) == 0
    assert 'steps 0..16 ' in capsys.readouterr().out
