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
Negative prices: the guarantees hold for the shifted stage cost ``l + c``.

The cost-decrease inequality, summed to a fixed absolute step, is the same for ``l`` and
``l + c`` (the constant cancels), so it must hold on negative prices as it is; the analytic
bound on ``L`` must stay above the sampled one when prices change sign.
"""

import numpy as np
from pgmpc_ros.core import theory
from pgmpc_ros.core.pgmpc import PolicyGuidedMPC
from pgmpc_ros.core.problem import TerminalIngredients
from pgmpc_ros.energy.lipschitz import rule_policy_lipschitz_bound
from pgmpc_ros.energy.model import cost_shift, energy_ocp, EnergyParams, RulePolicy
from pgmpc_ros.solvers.factory import make_solver

GAMMA, N, STEPS = 0.97, 24, 60
PARAMS = EnergyParams(p_bar=0.5)
POLICY = RulePolicy(PARAMS)
OCP = energy_ocp(PARAMS, N=N, gamma=GAMMA)
X0 = np.array([1200.0, 6720.0])


def negative_profile():
    """Return a daily cycle whose nights are below zero, as on a windy day-ahead market."""
    k = np.arange(STEPS + N + theory.truncation_length(GAMMA))
    return (0.6 + 0.9 * np.sin(2 * np.pi * (k - 10) / 48)).reshape(-1, 1)


def test_cost_decrease_holds_on_negative_prices():
    w = negative_profile()
    assert w.min() < 0.0 and cost_shift(PARAMS, float(w.min())) > 0.0
    end = theory.tail_end(w.shape[0], STEPS, N, GAMMA)
    rho = rule_policy_lipschitz_bound(PARAMS, w[:end, 0], GAMMA, STEPS + N)
    terminal = TerminalIngredients(1680.0, rho)
    assert theory.policy_approximation_error(rho, terminal) == 0.0
    controller = PolicyGuidedMPC(OCP, POLICY, make_solver(OCP, terminal, 'production'),
                                 terminal)
    trace = theory.trace_pgmpc(controller, X0, w, STEPS)
    assert np.all(trace.levels == 0)
    assert np.min(trace.stage_costs) < 0.0        # the site is paid to import
    decrease = theory.check_cost_decrease(OCP, POLICY, terminal, trace, w, 0.0, end)
    assert decrease.holds(), decrease.min_margin


def test_analytic_bound_covers_the_sampled_L_when_prices_change_sign():
    w = negative_profile()
    end = theory.tail_end(w.shape[0], STEPS, N, GAMMA)
    estimate = theory.lipschitz_estimate(OCP, POLICY, w, n_pairs=60, seed=1, margin=0.5,
                                         k_max=STEPS + N, end=end)
    bound = rule_policy_lipschitz_bound(PARAMS, w[:end, 0], GAMMA, STEPS + N)
    assert estimate.L_sampled <= bound + 1e-9
    # all prices negative (all below p_bar): the bound is the largest |p| / eta2
    negative = -np.abs(w[:end, 0]) - 0.1
    assert rule_policy_lipschitz_bound(PARAMS, negative, GAMMA) == np.max(
        np.abs(negative)) / PARAMS.eta2
