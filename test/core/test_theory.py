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
The paper's closed-loop guarantees (section III) checked on closed-loop runs.

In the paper's own setting (the default scenario: ``gamma = 1``, ``N = 48``, ``tau = 1680``)
two slow tests run all 1152 steps: ``rho = 1.5`` below the analytic bound ``L = 3.32`` with
``d = (L - rho) tau > 0``, and the corollary's ``d = 0`` with ``rho = L``.

With ``gamma = 0.97`` and ``d = 0`` (``tau = 0``; or ``rho`` above the sampled ``L`` with a
margin; or ``rho`` at the rule policy's analytic bound on ``L``) the cost-decrease
inequality must hold at every step and the transient bound for every ``T``, within
``CHECK_RTOL`` (1e-6) of the run's cost scale. Negative controls show the checks can fail.
"""

import dataclasses
import functools

from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
from pgmpc_ros.core import theory
from pgmpc_ros.core.pgmpc import PolicyGuidedMPC, predict, x_f0, x_f_update
from pgmpc_ros.core.policy import phi_pi
from pgmpc_ros.core.problem import TerminalIngredients
from pgmpc_ros.energy.lipschitz import rule_policy_lipschitz_bound
from pgmpc_ros.energy.model import energy_ocp, EnergyParams, RulePolicy
from pgmpc_ros.energy.price_profile import default_prices, DEFAULT_X0
from pgmpc_ros.energy.scenario import default_scenario
from pgmpc_ros.solvers.cvxpy_solver import CvxpySolver
from pgmpc_ros.solvers.factory import make_solver
import pytest

GAMMA = 0.97
N = 24
STEPS = 80
TAU = 1680.0
PARAMS = EnergyParams()
POLICY = RulePolicy(PARAMS)
OCP = energy_ocp(PARAMS, N=N, gamma=GAMMA)
W = default_prices().reshape(-1, 1)
X0 = np.array(DEFAULT_X0)
END = theory.tail_end(W.shape[0], STEPS, N, GAMMA)


def run_checks(ocp, terminal, w, x0, steps, d_claim, controller_cls=PolicyGuidedMPC,
               solver=None, backend='cvxpy'):
    """Run ``controller_cls`` in closed loop and return (trace, cost decrease, transient)."""
    if solver is None:
        solver = make_solver(ocp, terminal, backend)
    else:
        solver.set_terminal(terminal)
    controller = controller_cls(ocp, POLICY, solver, terminal)
    trace = theory.trace_pgmpc(controller, x0, w, steps)
    end = theory.tail_end(w.shape[0], steps, ocp.N, ocp.gamma)
    decrease = theory.check_cost_decrease(ocp, POLICY, terminal, trace, w, d_claim, end)
    transient = theory.check_transient_bound(ocp, POLICY, x0, trace.stage_costs, w,
                                             d_claim, end, Vbar=decrease.Vbar)
    return trace, decrease, transient


@pytest.fixture(scope='module')
def estimate():
    """Sample ``L`` over the steps the run's centres belong to (seeded)."""
    return theory.lipschitz_estimate(OCP, POLICY, W, n_pairs=150, seed=3, margin=0.5,
                                     k_max=STEPS + N, end=END)


def test_truncation_length_makes_the_tail_negligible():
    K = theory.truncation_length(GAMMA)
    assert GAMMA ** K <= theory.TRUNCATION_RTOL * (1 - GAMMA) < GAMMA ** (K - 1)
    assert theory.truncation_length(1.0) is None
    assert END == min(W.shape[0], STEPS + N + K)
    # Cutting the rollout K steps later changes J_pi by at most rtol * max stage cost.
    short = theory.J_pi_at(OCP, POLICY, X0, W, 0, K)
    longer = theory.J_pi_at(OCP, POLICY, X0, W, 0, W.shape[0])
    max_stage = 90.0 * float(W.max())
    assert 0.0 <= longer - short <= theory.TRUNCATION_RTOL * max_stage


@pytest.mark.parametrize('backend', ['cvxpy', 'production', 'casadi'])
def test_solver_objective_is_V_N(backend):
    # cvxpy minimises gamma^N rho t with t >= |x(N) - x_f|: t must be tight at the optimum.
    terminal = TerminalIngredients(TAU, 1.5)
    solver = make_solver(OCP, terminal, backend)
    x_f = x_f0(OCP, POLICY, X0, W[:N])
    objective = theory.V_N0(solver, X0, x_f, W[:N])
    plan = solver.solve(X0, W[:N], x_f)
    assert plan.ok
    assert objective == pytest.approx(
        theory.V_N(OCP, terminal, X0, x_f, plan.u, W[:N]), rel=1e-7, abs=1e-6)
    assert np.linalg.norm(plan.x[N] - x_f) <= TAU + 1e-6  # the optimum is in U_N(x, x_f)


def test_shifted_cost_starts_below_J_pi():
    terminal = TerminalIngredients(TAU, 1.5)
    solver = CvxpySolver(OCP, terminal)
    x_f = x_f0(OCP, POLICY, X0, W[:N])
    objective = theory.V_N0(solver, X0, x_f, W[:N])
    # The policy's own inputs reach x_f exactly: V_N of them plus gamma^N J_pi(x_f) is
    # J_pi(x0) (the Bellman equation unrolled), and the optimum can only be lower.
    _, inputs = phi_pi(OCP, POLICY, X0, W[:N])
    J0 = theory.J_pi_at(OCP, POLICY, X0, W, 0, END)
    V_policy = theory.V_N(OCP, terminal, X0, x_f, inputs, W[:N])
    assert V_policy + GAMMA ** N * theory.J_pi_at(OCP, POLICY, x_f, W, N, END) == \
        pytest.approx(J0, rel=1e-12)
    vbar = theory.Vbar_N0(OCP, POLICY, objective, x_f, W, 0, END)
    assert vbar <= J0 + 1e-6 * J0
    assert vbar < 0.99 * J0  # the optimisation finds something cheaper than the policy


def test_d_zero_for_tau_zero_or_rho_above_L_positive_otherwise(estimate):
    L = estimate.L
    assert L == pytest.approx(1.5 * estimate.L_sampled)
    assert theory.policy_approximation_error(estimate, TerminalIngredients(0.0, 0.1)) == 0.0
    assert theory.policy_approximation_error(estimate, TerminalIngredients(TAU, L)) == 0.0
    assert theory.policy_approximation_error(estimate,
                                             TerminalIngredients(TAU, 2 * L)) == 0.0
    low = TerminalIngredients(TAU, 0.5 * L)
    assert theory.policy_approximation_error(estimate, low) == pytest.approx(0.5 * L * TAU)
    assert theory.policy_approximation_error(2.0, TerminalIngredients(10.0, 1.5)) == 5.0


def test_sampled_L_is_below_the_analytic_bound_and_reproducible(estimate):
    bound = rule_policy_lipschitz_bound(PARAMS, W[:END, 0], GAMMA, STEPS + N)
    assert 0.5 < estimate.L_sampled <= bound + 1e-9
    pair = (estimate.worst_x1, estimate.worst_x2)
    slope = abs(theory.J_pi_at(OCP, POLICY, pair[0], W, estimate.worst_step, END)
                - theory.J_pi_at(OCP, POLICY, pair[1], W, estimate.worst_step, END)) \
        / np.linalg.norm(pair[0] - pair[1])
    assert slope == pytest.approx(estimate.L_sampled)
    # Seeded: the same seed gives the same estimate.
    small = [theory.lipschitz_estimate(OCP, POLICY, W, n_pairs=20, seed=5, k_max=30,
                                       end=400, refine=False) for _ in range(2)]
    assert (small[0].L_sampled, small[0].worst_step) == \
        (small[1].L_sampled, small[1].worst_step)
    np.testing.assert_array_equal(small[0].worst_x1, small[1].worst_x1)
    # The analytic bound is attained up to the discount: from an empty large battery at a
    # step with price >= p_bar both states of a pair discharge to 0 at once.
    k = int(np.argmax(W[:END - 1, 0]))
    assert W[k, 0] >= PARAMS.p_bar
    a, b = np.array([0.0, 10.0]), np.array([0.0, 20.0])
    slope = abs(theory.J_pi_at(OCP, POLICY, a, W, k, END)
                - theory.J_pi_at(OCP, POLICY, b, W, k, END)) / 10.0
    assert slope == pytest.approx(PARAMS.eta2 * W[k, 0], rel=1e-9)
    assert slope <= rule_policy_lipschitz_bound(PARAMS, W[:END, 0], GAMMA) + 1e-9


def test_policy_at_evaluates_each_step_with_the_policy_in_force_there():
    # a threshold that moves from step to step: the rule of an odd step always charges,
    # that of an even step always discharges; step k uses the threshold of k only
    thresholds = [10.0 if k % 2 else -10.0 for k in range(41)]
    rules = [RulePolicy(dataclasses.replace(PARAMS, p_bar=t)) for t in thresholds]
    est = theory.lipschitz_estimate(OCP, POLICY, W, n_pairs=30, seed=2, k_max=40, end=400,
                                    policy_at=rules.__getitem__)
    k, x1, x2 = est.worst_step, est.worst_x1, est.worst_x2
    slope = abs(theory.J_pi_at(OCP, rules[k], x1, W, k, 400)
                - theory.J_pi_at(OCP, rules[k], x2, W, k, 400)) / np.linalg.norm(x1 - x2)
    assert slope == pytest.approx(est.L_sampled)
    fixed = theory.lipschitz_estimate(OCP, POLICY, W, n_pairs=30, seed=2, k_max=40, end=400)
    assert est.L_sampled != pytest.approx(fixed.L_sampled)
    same = theory.lipschitz_estimate(OCP, POLICY, W, n_pairs=30, seed=2, k_max=40, end=400,
                                     policy_at=lambda k: POLICY)
    assert (same.L_sampled, same.worst_step) == (fixed.L_sampled, fixed.worst_step)
    np.testing.assert_array_equal(same.worst_x1, fixed.worst_x1)
    # each step's slope stays below that step's analytic bound B(k)
    for k in range(41):
        bound = rule_policy_lipschitz_bound(PARAMS, W[k:400, 0], GAMMA, 0, thresholds[k:])
        assert abs(theory.J_pi_at(OCP, rules[k], x1, W, k, 400)
                   - theory.J_pi_at(OCP, rules[k], x2, W, k, 400)) \
            <= bound * np.linalg.norm(x1 - x2) + 1e-9


@pytest.mark.parametrize('setting, backend', [
    ('tau0', 'cvxpy'), ('rho_above_sampled_L', 'cvxpy'),
    ('tau0', 'production'), ('rho_above_sampled_L', 'production'), ('tau0', 'casadi')])
def test_guarantees_hold_at_every_step_on_the_energy_example(setting, backend, estimate):
    if setting == 'tau0':
        terminal = TerminalIngredients(0.0, 1.5)
    else:
        terminal = TerminalIngredients(TAU, estimate.L)
    d_claim = theory.policy_approximation_error(estimate, terminal)
    assert d_claim == 0.0
    trace, decrease, transient = run_checks(OCP, terminal, W, X0, STEPS, d_claim,
                                            backend=backend)
    assert np.all(trace.levels == 0)
    assert decrease.margins.shape == (STEPS - 1,)
    assert decrease.min_margin >= -theory.CHECK_RTOL * decrease.scale
    assert np.max(decrease.objective_gap) <= theory.CHECK_RTOL * decrease.scale
    assert decrease.holds()
    assert transient.margins.shape == (STEPS,)
    assert transient.tail_margins.shape == (STEPS - 1,)
    assert transient.min_margin >= -theory.CHECK_RTOL * transient.scale
    assert transient.min_tail_margin >= -theory.CHECK_RTOL * transient.scale
    assert transient.holds()
    if setting == 'rho_above_sampled_L':
        # Not vacuous: the plans do use the region (they end away from the centre).
        ends = [predict(OCP, trace.states[k], trace.plan_u[k], W[k:k + N])[N]
                for k in range(STEPS)]
        gaps = [np.linalg.norm(e - c) for e, c in zip(ends, trace.centres[:STEPS])]
        assert max(gaps) > 1.0


@functools.lru_cache(maxsize=None)
def papers_setting():
    """Return the default scenario (gamma = 1, N = 48), its profile, J_pi's end and ``L``."""
    scenario = default_scenario()
    w = scenario.prices.reshape(-1, 1)
    end = theory.tail_end(w.shape[0], scenario.steps, scenario.N, scenario.gamma)
    # an upper bound on L (the sampled estimate is a lower one): d from it is a valid claim
    L = rule_policy_lipschitz_bound(scenario.params, w[:end, 0], scenario.gamma,
                                    scenario.steps + scenario.N)
    return scenario, w, end, L


def papers_run(rho):
    """Run PG-MPC on the whole default scenario with ``rho``; return the checks with ``d``."""
    scenario, w, end, L = papers_setting()
    ocp, policy = scenario.ocp, RulePolicy(scenario.params)
    terminal = TerminalIngredients(scenario.terminal.tau, rho)
    d_claim = theory.policy_approximation_error(L, terminal)
    controller = PolicyGuidedMPC(ocp, policy, make_solver(ocp, terminal), terminal)
    trace = theory.trace_pgmpc(controller, np.array(scenario.x0), w, scenario.steps)
    decrease = theory.check_cost_decrease(ocp, policy, terminal, trace, w, d_claim, end)
    transient = theory.check_transient_bound(ocp, policy, np.array(scenario.x0),
                                             trace.stage_costs, w, d_claim, end,
                                             Vbar=decrease.Vbar)
    return trace, decrease, transient


@pytest.mark.slow
def test_guarantees_hold_in_the_papers_own_setting_with_d():
    """The default scenario, rho = 1.5 < L: d > 0, all 1152 steps (10 s of CPU)."""
    scenario, w, end, L = papers_setting()
    assert (scenario.gamma, scenario.N, scenario.steps) == (1.0, 48, 1152)
    assert scenario.terminal.rho == 1.5 < L and end == w.shape[0]
    trace, decrease, transient = papers_run(scenario.terminal.rho)
    assert decrease.d == pytest.approx((L - 1.5) * scenario.terminal.tau) and decrease.d > 0
    assert np.all(trace.levels == 0)
    assert decrease.margins.shape == (scenario.steps - 1,)
    assert decrease.holds() and transient.holds()
    # d is needed: without it the cost-decrease inequality fails at some steps
    without = theory.check_cost_decrease(scenario.ocp, RulePolicy(scenario.params),
                                         scenario.terminal, trace, w, 0.0, end)
    assert without.min_margin < -100 * theory.CHECK_RTOL * without.scale


@pytest.mark.slow
def test_the_corollary_d_zero_holds_in_the_papers_setting_with_rho_at_L():
    """The same run with rho = L (the analytic bound, 3.32): d = 0, all 1152 steps."""
    scenario, w, end, L = papers_setting()
    trace, decrease, transient = papers_run(L)
    assert decrease.d == 0.0 and transient.d == 0.0
    assert np.all(trace.levels == 0)
    assert decrease.holds() and transient.holds()
    assert transient.margins.shape == (scenario.steps,)


def test_the_trace_is_the_closed_loop_of_simulate():
    """One closed loop: the trace's run equals ``simulate``'s bit for bit, solves recorded."""
    from pgmpc_ros.core.closed_loop import simulate
    from pgmpc_ros.core.solver import RecordingSolver
    terminal = TerminalIngredients(TAU, 1.5)
    steps = 12
    controller = PolicyGuidedMPC(OCP, POLICY, make_solver(OCP, terminal), terminal)
    solver = controller.solver
    trace = theory.trace_pgmpc(controller, X0, W, steps)
    assert controller.solver is solver                  # the recorder is removed again
    run = simulate(OCP, controller, X0, W, steps)
    np.testing.assert_array_equal(trace.states, run.states)
    np.testing.assert_array_equal(trace.inputs, run.inputs)
    np.testing.assert_array_equal(trace.stage_costs, run.stage_costs)
    np.testing.assert_array_equal(trace.levels, run.levels)
    np.testing.assert_array_equal(trace.centres[:steps], run.centres)
    recorder = RecordingSolver(solver)
    controller.solver = recorder
    again = simulate(OCP, controller, X0, W, steps)
    np.testing.assert_array_equal(again.inputs, run.inputs)
    assert len(recorder.calls) == len(recorder.cpu_s) == steps
    assert np.array_equal(recorder.calls[0].x, X0) and recorder.calls[0].warm_u is None
    assert recorder.calls[1].warm_u is not None                 # the candidate zeta
    objectives = [call.plan.objective for call in recorder.calls]
    np.testing.assert_array_equal(trace.objectives, objectives)
    assert recorder.last is recorder.calls[-1].plan


class RejectedAt:
    """The production solver, but its plan at call ``bad`` is 'optimal' and outside ``U``."""

    def __init__(self, inner, bad):
        self.inner, self.bad, self.calls = inner, bad, 0

    def set_terminal(self, terminal):
        self.inner.set_terminal(terminal)

    def solve(self, x, w, x_f=None, warm_u=None):
        from dataclasses import replace
        plan = self.inner.solve(x, w, x_f, warm_u=warm_u)
        self.calls += 1
        if self.calls - 1 == self.bad:
            u = plan.u.copy()
            u[0, 2] = 1e4
            return replace(plan, u=u)
        return plan


def test_the_trace_records_the_plan_applied_at_a_fallback_step():
    from pgmpc_ros.core.pgmpc import CANDIDATE, SOLVED, zeta
    terminal = TerminalIngredients(TAU, 1.5)
    steps, bad = 6, 3
    controller = PolicyGuidedMPC(OCP, POLICY, RejectedAt(make_solver(OCP, terminal), bad),
                                 terminal)
    trace = theory.trace_pgmpc(controller, X0, W, steps)
    assert trace.levels[bad] == CANDIDATE
    assert np.all(np.delete(trace.levels, bad) == SOLVED)
    # the candidate built at the step before, not the rejected plan
    x0_N = predict(OCP, trace.states[bad - 1], trace.plan_u[bad - 1], W[bad - 1:])[N]
    candidate = zeta(POLICY, trace.plan_u[bad - 1], x0_N, W[bad - 1 + N])
    np.testing.assert_array_equal(trace.plan_u[bad], candidate)
    assert trace.plan_u[bad][0, 2] != 1e4
    np.testing.assert_allclose(trace.inputs[bad], candidate[0], atol=1e-9)
    assert np.isnan(trace.objectives[bad])
    assert np.all(np.isfinite(np.delete(trace.objectives, bad)))


class OffByOneCentre(PolicyGuidedMPC):
    """A bug on purpose: ``x_f+ = f(x0(N), pi(x0(N)))`` with the price of step k+N-1."""

    def step(self, x, w):
        decision = super().step(x, w)
        x0_N = decision.plan_x[self.ocp.N]
        self.x_f = x_f_update(self.ocp, self.policy, x0_N, w[self.ocp.N - 1])
        return decision


def test_checker_catches_a_wrong_centre_update():
    # A daily price cycle through p_bar, so that the policy's decision at step k+N-1 and at
    # step k+N differ now and then (a fixed profile: independent of the default's tuning).
    k = np.arange(STEPS + N + theory.truncation_length(GAMMA))
    w = (PARAMS.p_bar + 0.8 * np.sin(2 * np.pi * k / 48)).reshape(-1, 1)
    terminal = TerminalIngredients(0.0, 1.5)
    _, right, _ = run_checks(OCP, terminal, w, X0, STEPS, 0.0)
    assert right.holds()
    _, wrong, _ = run_checks(OCP, terminal, w, X0, STEPS, 0.0, OffByOneCentre)
    assert np.all(wrong.solved)
    assert not wrong.holds()
    assert wrong.min_margin < -100 * theory.CHECK_RTOL * wrong.scale


def test_checker_catches_a_controller_worse_than_the_policy():
    # Always charge the large battery at the top rate and buy the demand: never cheaper
    # than the policy, so the transient bound must fail once the extra cost adds up.
    u = np.array([PARAMS.e_ref, 0.0, PARAMS.u_max, 0.0, 0.0])
    costs = [float(OCP.l(X0, u, W[k])) for k in range(STEPS)]
    transient = theory.check_transient_bound(OCP, POLICY, X0, costs, W, 0.0, END)
    assert not transient.holds()
    assert transient.margins[0] > 0.0 > transient.margins[-1]
    # A generous enough d claim restores the bound: the checks use d as the paper does.
    generous = theory.check_transient_bound(OCP, POLICY, X0, costs, W, 1e4, END)
    assert generous.holds()


# --- property-based: random price profiles and initial states --------------------------

H_STEPS, H_N = 40, 12
H_OCP = energy_ocp(PARAMS, N=H_N, gamma=GAMMA)
H_ROWS = H_STEPS + H_N + theory.truncation_length(GAMMA)


@functools.lru_cache(maxsize=None)
def h_solver(tau):
    """One production solver per region radius, reused (only parameter values change)."""
    return make_solver(H_OCP, TerminalIngredients(tau, 1.0), 'production')


stretches = st.lists(
    st.tuples(st.integers(3, 30), st.floats(0.0, 1.99), st.integers(3, 30),
              st.floats(2.0, 5.0)),
    min_size=1, max_size=4)


def build_profile(pattern, noise_seed):
    """Alternate cheap and expensive stretches, repeat, add seeded noise (clipped >= 0)."""
    cycle = np.concatenate([np.r_[np.full(n1, p1), np.full(n2, p2)]
                            for n1, p1, n2, p2 in pattern])
    prices = np.resize(cycle, H_ROWS)
    prices = prices + 0.05 * np.random.default_rng(noise_seed).standard_normal(H_ROWS)
    return np.maximum(prices, 0.0).reshape(-1, 1)


@settings(max_examples=25, deadline=30000, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(pattern=stretches, noise_seed=st.integers(0, 2 ** 16),
       x1=st.floats(0.0, PARAMS.x1_max), x2=st.floats(0.0, PARAMS.x2_max),
       use_region=st.booleans())
def test_guarantees_hold_for_random_prices_and_initial_states(
        pattern, noise_seed, x1, x2, use_region):
    w = build_profile(pattern, noise_seed)
    x0 = np.array([x1, x2])
    if use_region:
        # rho at the rule policy's analytic bound on L: d = 0 is guaranteed.
        end = theory.tail_end(w.shape[0], H_STEPS, H_N, GAMMA)
        rho = max(1e-3, rule_policy_lipschitz_bound(PARAMS, w[:end, 0], GAMMA,
                                                    H_STEPS + H_N))
        terminal = TerminalIngredients(TAU, rho)
    else:
        terminal = TerminalIngredients(0.0, 1.0)
    assert theory.policy_approximation_error(terminal.rho, terminal) == 0.0
    trace, decrease, transient = run_checks(H_OCP, terminal, w, x0, H_STEPS, 0.0,
                                            solver=h_solver(terminal.tau))
    assert np.all(trace.levels == 0)
    assert decrease.min_margin >= -theory.CHECK_RTOL * decrease.scale, decrease.margins
    assert decrease.holds()
    assert transient.min_margin >= -theory.CHECK_RTOL * transient.scale
    assert transient.min_tail_margin >= -theory.CHECK_RTOL * transient.scale
