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

r"""
The closed-loop guarantees of PG-MPC as executable checks (paper, section III).

The quantities, with ``phi_hat`` the prediction (:func:`~pgmpc_ros.core.pgmpc.predict`):

.. math::

    V_N(x, x_f, \mathbf{u}) &:= \sum_{k=0}^{N-1} \gamma^k \ell(\hat\phi(k; x, \mathbf{u}), u(k))
        + \gamma^N V_f(\hat\phi(N; x, \mathbf{u}), x_f), \\
    V_N^0(x, x_f) &:= \min_{\mathbf{u} \in \mathcal{U}_N(x, x_f)} V_N(x, x_f, \mathbf{u}), \\
    \bar V_N^0(x, x_f) &:= V_N^0(x, x_f) + \gamma^N J_\pi(x_f),

and the two inequalities the paper proves for the closed loop ``(x, x_f)+ = h(x, x_f)``,
the cost decrease (eq. cost_decrease) and the transient performance bound (eq.
perf_bound) for every ``T >= 1``:

.. math::

    \gamma \bar V_N^0(x^+, x_f^+) &\le \bar V_N^0(x, x_f) - \ell(x, \kappa(x, x_f))
        + \gamma^N d, \\
    \sum_{k=0}^{T-1} \gamma^k \ell_\kappa(k, x) &\le J_\pi(x)
        + \gamma^N \sum_{k=0}^{T-1} \gamma^k d.

Here: :func:`V_N`, :func:`V_N0` (the solver's ``Plan.objective``), :func:`Vbar_N0`; a
sampled estimate of the Lipschitz constant ``L`` of ``J_pi`` (:func:`lipschitz_estimate`)
and the ``d = max{0, (L - rho) tau}`` it implies (:func:`policy_approximation_error`); a
recorded closed-loop run of PG-MPC (:func:`trace_pgmpc`) and, along it, both inequalities
checked at every step (:func:`check_cost_decrease`, :func:`check_transient_bound`), with
per-step margins in frozen dataclasses. The energy example's analytic upper bound on
``L`` for its rule policy is :func:`pgmpc_ros.energy.lipschitz.rule_policy_lipschitz_bound`.

Time-augmented state and truncation. The price is part of the state ``(x, k)``, so
``J_pi`` of a state at step ``j`` is the policy rollout on the prices ``w(j), w(j+1), ...``;
the centre ``x_f`` used at step ``k`` belongs to step ``k + N``. Every ``J_pi`` here is
summed up to one fixed absolute step ``end`` (:func:`tail_end`): the first of the end of the
price profile and ``steps + N + K``, where ``K`` (:func:`truncation_length`) makes
``gamma^K <= rtol (1 - gamma)``, so the dropped tail is at most ``rtol`` times the largest
stage cost. Summing to a fixed absolute step keeps the Bellman equation
``J_pi(x) = l(x, pi(x)) + gamma J_pi(f(x, pi(x)))`` exact along the run; it is the paper's
``J_pi`` for the profile extended by zero prices after ``end`` (stage cost 0, still >= 0),
so the inequalities checked here are exact statements about that problem; each ``J_pi``
differs from the untruncated one by at most ``rtol`` times the largest stage cost when the
profile has ``K`` rows beyond ``steps + N``.

What the tests check (``test/core/test_theory.py``). With ``gamma = 0.97`` and ``d = 0``
(``tau = 0``, or ``rho`` set to the sampled ``L``) both inequalities hold at every
closed-loop step of the energy example, with the production, the reference (cvxpy) and the
CasADi solver, within :data:`CHECK_RTOL` of the run's cost scale; a hypothesis test runs
them over random price profiles and initial states; two tests make sure the checker fails
on a wrong centre update and on a controller worse than the policy. In the paper's own
setting (the default scenario: ``gamma = 1``, ``N = 48``, ``tau = 1680``, all 1152 steps)
with ``L`` the rule policy's analytic bound 3.32: for ``rho = 1.5`` both inequalities hold
with ``d = (L - rho) tau = 3065`` (the cost decrease uses up to 73 of it, and fails at 31
steps without it), and for ``rho = L`` with ``d = 0``.

``python -m pgmpc_ros.cli.theory`` prints the sampled ``L`` on the default scenario::

    gamma=0.97 pairs=400 seed=0 steps 0..148 K=796 end=944
    guide: fixed p_bar=2 (the paper's rule)
    L_sampled=2.367239 (lower bound on L; at step 144, x1=[1021.4, 67.8], x2=[1012.4, 51.0])
    analytic bound for the guide: L <= 2.768869
    d(tau=1680, rho=1.5) from L_sampled = 1456.962

So the paper's ``rho = 1.5`` is below ``L`` for this policy and scenario: with its
``tau = 1680``, ``d > 0`` and the guarantees hold up to the ``gamma^N d`` terms;
``rho >= 2.77`` (or ``tau = 0``) makes ``d = 0``. These figures are for this setting:
``gamma = 0.97``, whose weights make ``J_pi`` a sum over about 800 steps, from the steps
``0..148`` (100 steps and the horizon ``N = 48``). Over the whole 24-day episode with
``gamma = 1`` (``J_pi`` over the rest of the episode, as ``pgmpc_sweep --lipschitz auto``
uses it) the analytic bound is 3.32.
"""

from dataclasses import dataclass
import math
from typing import Callable, Optional, Sequence, Tuple

import numpy as np

from pgmpc_ros.core.closed_loop import simulate
from pgmpc_ros.core.pgmpc import predict, RECENTRED, SOLVED
from pgmpc_ros.core.policy import J_pi, Policy
from pgmpc_ros.core.problem import EconomicOCP, TerminalIngredients
from pgmpc_ros.core.solver import RecordingSolver
from pgmpc_ros.core.terminal import d, terminal_distance, V_f

#: Relative size of the dropped tail of ``J_pi`` (see :func:`truncation_length`).
TRUNCATION_RTOL = 1e-9

#: Tolerance of the checks, relative to the cost scale of the run (the largest shifted cost,
#: or ``J_pi(x(0))``): solver accuracy (Clarabel's default gaps ~1e-8, IPOPT's 1e-8) and the
#: snapping of ``u0(0)`` to ``U`` leave residuals; the worst seen where the inequality is
#: tight (random price profiles) is 1.7e-8 of the scale, so 1e-6 leaves a factor of ~50.
CHECK_RTOL = 1e-6


def _frozen(values, dtype=float) -> np.ndarray:
    arr = np.array(values, dtype=dtype)
    arr.setflags(write=False)
    return arr


def truncation_length(gamma: float, rtol: float = TRUNCATION_RTOL) -> Optional[int]:
    """
    Return the rollout length ``K`` after which ``J_pi``'s tail is negligible.

    ``K`` is the least integer with ``gamma^K <= rtol (1 - gamma)``; the tail
    ``sum_{k>=K} gamma^k l_pi(k, x)`` is then at most ``rtol * max l``. For
    ``gamma = 0.97`` and ``rtol = 1e-9``, ``K = 796``.

    Parameters
    ----------
    gamma : float
        Discount factor in ``(0, 1]``.
    rtol : float
        Bound on the tail relative to the largest stage cost.

    Returns
    -------
    int or None
        ``K``; None for ``gamma = 1`` (no discounting: sum to the end of the profile).

    """
    if not (0.0 < gamma <= 1.0):
        raise ValueError(f'gamma must lie in (0, 1], got {gamma}')
    if not (0.0 < rtol < 1.0):
        raise ValueError(f'rtol must lie in (0, 1), got {rtol}')
    if gamma == 1.0:
        return None
    return int(math.ceil(math.log(rtol * (1.0 - gamma)) / math.log(gamma)))


def tail_end(rows: int, steps: int, N: int, gamma: float,
             rtol: float = TRUNCATION_RTOL) -> int:
    """
    Return the absolute step ``end`` at which every ``J_pi`` of a run is cut.

    ``end = min(rows, steps + N + K)`` with ``K`` from :func:`truncation_length`: the run's
    last centre belongs to step ``steps + N``, so each rollout has ``K`` steps when the
    profile is long enough, and is cut at the end of the profile otherwise.

    Parameters
    ----------
    rows : int
        Rows of step data (length of the price profile).
    steps : int
        Closed-loop steps of the run.
    N : int
        Horizon.
    gamma : float
        Discount factor.
    rtol : float
        See :func:`truncation_length`.

    Returns
    -------
    int
        ``end``.

    """
    K = truncation_length(gamma, rtol)
    return rows if K is None else min(rows, steps + N + K)


def J_pi_at(ocp: EconomicOCP, policy: Policy, x: np.ndarray, w: np.ndarray, k: int,
            end: int) -> float:
    r"""
    Return ``J_pi`` of the time-augmented state ``(x, k)``, truncated at step ``end``.

    .. math::

        J_\pi((x, k)) = \sum_{j=0}^{end - k - 1} \gamma^j \ell_\pi(j, (x, k))

    The time-augmented state ``(x, k)`` sees the prices ``w(k), ..., w(end - 1)``.

    Parameters
    ----------
    ocp : EconomicOCP
        The problem.
    policy : Policy
        The guiding policy.
    x : numpy.ndarray
        The physical state.
    w : numpy.ndarray
        The whole step-data profile, ``(rows, n_w)``.
    k : int
        The step of ``x``.
    end : int
        Absolute step where the sum stops (see :func:`tail_end`).

    Returns
    -------
    float
        The truncated policy value (0 when ``k >= end``).

    """
    w = np.asarray(w, dtype=float).reshape(-1, ocp.n_w)
    return J_pi(ocp, policy, x, w[k:end]) if k < end else 0.0


def V_N(ocp: EconomicOCP, terminal: TerminalIngredients, x: np.ndarray, x_f: np.ndarray,
        u: np.ndarray, w: np.ndarray) -> float:
    r"""
    Return the PG-MPC objective of an input sequence.

    .. math::

        V_N(x, x_f, \mathbf{u}) := \sum_{k=0}^{N-1} \gamma^k
        \ell\bigl(\hat\phi(k; x, \mathbf{u}), u(k)\bigr)
        + \gamma^N V_f\bigl(\hat\phi(N; x, \mathbf{u}), x_f\bigr)

    Parameters
    ----------
    ocp : EconomicOCP
        The problem (gives ``l``, ``f``, ``gamma``).
    terminal : TerminalIngredients
        Gives ``rho``.
    x, x_f : numpy.ndarray
        Initial state and centre.
    u : numpy.ndarray
        Inputs ``u(0..N-1)``, shape ``(N, n_u)``.
    w : numpy.ndarray
        Step data ``w(k..k+N-1)``.

    Returns
    -------
    float
        The objective, evaluated on the model's own prediction from ``x``.

    """
    u = np.asarray(u, dtype=float)
    w = np.asarray(w, dtype=float).reshape(-1, ocp.n_w)
    n = u.shape[0]
    states = predict(ocp, np.asarray(x, float), u, w)
    stages = sum(ocp.gamma ** j * float(ocp.l(states[j], u[j], w[j])) for j in range(n))
    return stages + ocp.gamma ** n * V_f(ocp, terminal, states[n], x_f)


def V_N0(solver, x: np.ndarray, x_f: np.ndarray, w: np.ndarray) -> float:
    r"""
    Return the optimal value of the horizon problem (paper, eq. (pgmpc)).

    .. math::

        V_N^0(x, x_f) := \min_{\mathbf{u} \in \mathcal{U}_N(x, x_f)} V_N(x, x_f, \mathbf{u})

    It is the solver's ``Plan.objective`` (for the cvxpy solver: the discounted stages plus
    ``gamma^N rho t`` with the epigraph ``t >= |x(N) - x_f|``, which is tight at the optimum
    because ``rho > 0``).

    Parameters
    ----------
    solver : HorizonSolver
        A solver built with terminal ingredients.
    x, x_f : numpy.ndarray
        State and centre.
    w : numpy.ndarray
        Step data ``w(k..k+N-1)``.

    Returns
    -------
    float
        ``V_N^0``.

    Raises
    ------
    ValueError
        When the solve fails (``(x, x_f)`` outside ``Z_N`` or a solver failure).

    """
    plan = solver.solve(np.asarray(x, float), w, x_f)
    if not plan.ok:
        raise ValueError(f'V_N^0 undefined: the solve reports {plan.status}')
    return plan.objective


def Vbar_N0(ocp: EconomicOCP, policy: Policy, V_N0_value: float, x_f: np.ndarray,
            w: np.ndarray, k: int, end: int) -> float:
    r"""
    Return the shifted cost (paper, eq. shifted_cost).

    .. math::

        \bar V_N^0(x, x_f) := V_N^0(x, x_f) + \gamma^N J_\pi(x_f)

    The centre ``x_f`` of the solve at step ``k`` belongs to step ``k + N``, so its
    ``J_pi`` sees the prices from ``w(k + N)`` on (cut at ``end``, see :func:`tail_end`).

    Parameters
    ----------
    ocp : EconomicOCP
        The problem.
    policy : Policy
        The guiding policy.
    V_N0_value : float
        ``V_N^0(x, x_f)`` (the solver's objective).
    x_f : numpy.ndarray
        The centre.
    w : numpy.ndarray
        The whole step-data profile.
    k : int
        The step of the solve.
    end : int
        Absolute truncation step of ``J_pi``.

    Returns
    -------
    float
        ``Vbar_N^0``.

    """
    return float(V_N0_value) + ocp.gamma ** ocp.N * J_pi_at(ocp, policy, x_f, w, k + ocp.N, end)


@dataclass(frozen=True)
class LipschitzEstimate:
    """
    A sampled estimate of the Lipschitz constant ``L`` of ``J_pi`` (Assumption 2).

    ``L_sampled = max |J_pi(x1) - J_pi(x2)| / |x1 - x2|`` over the sampled pairs is a LOWER
    bound on the true ``L`` (the supremum over all pairs in ``X``), not a bound that
    guarantees ``d = 0``. ``L = (1 + margin) L_sampled`` adds a safety margin.

    Attributes
    ----------
    L_sampled : float
        The largest sampled slope.
    margin : float
        Relative safety margin, ``>= 0``.
    n_pairs : int
        Pairs sampled.
    seed : int
        Seed of the sampler.
    worst_step : int
        Step ``k`` of the pair that gave ``L_sampled``.
    worst_x1, worst_x2 : numpy.ndarray
        That pair.

    """

    L_sampled: float
    margin: float
    n_pairs: int
    seed: int
    worst_step: int
    worst_x1: np.ndarray
    worst_x2: np.ndarray

    @property
    def L(self) -> float:
        """Return the estimate with its safety margin, ``(1 + margin) L_sampled``."""
        return (1.0 + self.margin) * self.L_sampled


def lipschitz_estimate(ocp: EconomicOCP, policy: Policy, w: np.ndarray, n_pairs: int = 200,
                       seed: int = 0, margin: float = 0.0, k_max: Optional[int] = None,
                       end: Optional[int] = None, radius: Optional[float] = None,
                       refine: bool = True, policy_at: Optional[Callable[[int], Policy]] = None
                       ) -> LipschitzEstimate:
    r"""
    Estimate ``L`` in ``|J_pi(x1) - J_pi(x2)| <= L |x1 - x2|`` by sampling pairs in ``X``.

    Both states of a pair belong to the same step ``k`` (their time components coincide,
    as for ``x0(N)`` and ``x_f`` in the proof of the cost-decrease inequality) and differ
    only in ``ocp.terminal_idx``, the components the norm runs over. A third of the pairs
    are uniform in the box ``X``; a third a uniform state and a neighbour at a log-uniform
    distance in ``[radius / 1000, radius]`` (clipped to ``X``: steep local slopes); a third
    such neighbours of a state near a face of ``X`` (a component at such a distance from a
    bound), where rollouts saturate and ``J_pi`` is often steepest. ``refine`` evaluates
    the steepest pair again at up to 200 steps over ``0..k_max`` (its slope depends on the
    prices it meets). The result is a lower bound on the true ``L``.

    A guide whose rule changes from step to step is fixed within one control step ``k``
    (rollout, centre update and candidate all use the policy in force at ``k``), so the
    cost-decrease inequality of the solve at step ``k`` compares ``J_pi`` of that policy at
    ``x0(N)`` and ``x_f``, states of step ``k + N``. With ``policy_at`` the pair of step
    ``j`` is evaluated with ``pi_j = policy_at(j)``, the policy whose ``J_pi`` the states
    of step ``j`` enter (the caller maps ``j`` to the solve step ``j - N``):

    .. math::

        L = \max_{0 \le j \le k_{\max}} \sup_{x_1 \ne x_2 \in X}
            \frac{|J_{\pi_j}((x_1, j)) - J_{\pi_j}((x_2, j))|}{|x_1 - x_2|}.

    Parameters
    ----------
    ocp : EconomicOCP
        The problem; ``X`` must be a bounded box.
    policy : Policy
        The guiding policy.
    w : numpy.ndarray
        The step-data profile.
    n_pairs : int
        Number of pairs, ``>= 1``.
    seed : int
        Seed of ``numpy.random.default_rng``.
    margin : float
        Relative safety margin reported in :attr:`LipschitzEstimate.L`.
    k_max : int, optional
        Steps are drawn from ``0..k_max``; default: the whole profile.
    end : int, optional
        Absolute truncation step of ``J_pi``; default ``min(rows, k_max + K)``.
    radius : float, optional
        Neighbour distance; default 5% of the diagonal of ``X`` over ``terminal_idx``.
    refine : bool
        Re-evaluate the steepest pair at other steps (see above).
    policy_at : callable, optional
        ``policy_at(j)``: the policy whose ``J_pi`` the states of step ``j`` enter;
        default ``policy``.

    Returns
    -------
    LipschitzEstimate
        The estimate.

    """
    w = np.asarray(w, dtype=float).reshape(-1, ocp.n_w)
    rows = w.shape[0]
    _check_sampling(ocp, n_pairs, margin)
    k_max = rows - 1 if k_max is None else min(int(k_max), rows - 1)
    if end is None:
        K = truncation_length(ocp.gamma)
        end = rows if K is None else min(rows, k_max + K)
    idx = list(ocp.terminal_idx)
    if radius is None:
        radius = 0.05 * float(np.linalg.norm((ocp.x_ub - ocp.x_lb)[idx]))
    policy_at = policy_at or (lambda k: policy)
    best = _steepest_pair(ocp, policy_at, w, np.random.default_rng(seed), n_pairs, radius,
                          k_max, end)
    if refine and best[0] > 0.0:
        best = _refine(ocp, policy_at, best, w, k_max, end)
    return LipschitzEstimate(L_sampled=float(best[0]), margin=float(margin),
                             n_pairs=int(n_pairs), seed=int(seed), worst_step=best[1],
                             worst_x1=_frozen(best[2]), worst_x2=_frozen(best[3]))


def _sample_pair(ocp: EconomicOCP, rng: np.random.Generator, kind: int,
                 radius: float) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return one sampled pair of states of :func:`lipschitz_estimate`.

    Kind 0: both states uniform in ``X``. Kind 1: a uniform state and a neighbour at a
    log-uniform distance in ``[radius / 1000, radius]``. Kind 2: as 1 from a state with one
    component at such a distance from one of its bounds.
    """
    idx = list(ocp.terminal_idx)
    lo, hi = ocp.x_lb, ocp.x_ub
    x1 = rng.uniform(lo, hi)
    x2 = x1.copy()
    if kind == 0:
        x2[idx] = rng.uniform(lo[idx], hi[idx])
        return x1, x2
    if kind == 2:
        j = idx[int(rng.integers(len(idx)))]
        gap = radius * 10.0 ** rng.uniform(-3.0, 0.0)
        x1[j] = lo[j] + gap if rng.uniform() < 0.5 else hi[j] - gap
        x1 = np.clip(x1, lo, hi)
    step = rng.standard_normal(len(idx))
    length = radius * 10.0 ** rng.uniform(-3.0, 0.0)
    step *= length / max(float(np.linalg.norm(step)), 1e-300)
    x2 = x1.copy()
    x2[idx] = np.clip(x1[idx] + step, lo[idx], hi[idx])
    return x1, x2


def _check_sampling(ocp: EconomicOCP, n_pairs: int, margin: float) -> None:
    """Raise ``ValueError`` unless :func:`lipschitz_estimate` can sample with these inputs."""
    if n_pairs < 1:
        raise ValueError(f'n_pairs must be >= 1, got {n_pairs}')
    if margin < 0.0:
        raise ValueError(f'margin must be >= 0, got {margin}')
    if not (np.all(np.isfinite(ocp.x_lb)) and np.all(np.isfinite(ocp.x_ub))):
        raise ValueError('sampling needs a bounded state box X')


def _steepest_pair(ocp: EconomicOCP, policy_at: Callable[[int], Policy], w: np.ndarray,
                   rng: np.random.Generator, n_pairs: int, radius: float, k_max: int,
                   end: int) -> tuple:
    """Return (slope, step, x1, x2) of the steepest of ``n_pairs`` sampled pairs."""
    best = (0.0, 0, ocp.x_lb.copy(), ocp.x_lb.copy())
    for i in range(n_pairs):
        k = int(rng.integers(0, k_max + 1))
        x1, x2 = _sample_pair(ocp, rng, i % 3, radius)
        dist = terminal_distance(ocp, x1, x2)
        if dist <= 1e-9:
            continue
        slope = _slope(ocp, policy_at(k), x1, x2, w, k, end, dist)
        if slope > best[0]:
            best = (slope, k, x1, x2)
    return best


def _slope(ocp: EconomicOCP, policy: Policy, x1: np.ndarray, x2: np.ndarray, w: np.ndarray,
           k: int, end: int, dist: float) -> float:
    """Return ``|J_pi((x1, k)) - J_pi((x2, k))| / dist``."""
    return abs(J_pi_at(ocp, policy, x1, w, k, end) - J_pi_at(ocp, policy, x2, w, k, end)) / dist


def _refine(ocp: EconomicOCP, policy_at: Callable[[int], Policy], best: tuple, w: np.ndarray,
            k_max: int, end: int) -> tuple:
    """Return ``best`` (slope, step, x1, x2) after trying its pair at up to 200 steps."""
    _, _, x1, x2 = best
    dist = terminal_distance(ocp, x1, x2)
    for k in np.unique(np.linspace(0, k_max, min(k_max + 1, 200)).round().astype(int)):
        slope = _slope(ocp, policy_at(int(k)), x1, x2, w, int(k), end, dist)
        if slope > best[0]:
            best = (slope, int(k), x1, x2)
    return best


def policy_approximation_error(estimate, terminal: TerminalIngredients) -> float:
    r"""
    Return the policy approximation error for an estimate of ``L`` (paper, section II-C).

    .. math::

        d := \max\{0, (L - \rho) \tau\}

    Parameters
    ----------
    estimate : LipschitzEstimate or float
        The estimate (its :attr:`LipschitzEstimate.L`, margin included) or a number.
    terminal : TerminalIngredients
        ``tau`` and ``rho``.

    Returns
    -------
    float
        ``d`` from :func:`pgmpc_ros.core.terminal.d`. As ``L`` is estimated from below,
        this ``d`` is only as trustworthy as the estimate (use a margin, or ``tau = 0``).

    """
    L = estimate.L if isinstance(estimate, LipschitzEstimate) else float(estimate)
    return d(L, terminal)


@dataclass(frozen=True)
class PGMPCTrace:
    """
    A closed-loop run of PG-MPC with everything the guarantees talk about.

    Attributes
    ----------
    states : numpy.ndarray
        ``x(0..T)``, shape ``(T + 1, n_x)``.
    inputs : numpy.ndarray
        ``kappa(x(k), x_f(k))`` as applied, shape ``(T, n_u)``.
    stage_costs : numpy.ndarray
        ``l_kappa(k) = l(x(k), kappa(k))``, shape ``(T,)``.
    centres : numpy.ndarray
        ``x_f(0..T)``: ``x_f(k)`` is the centre of the solve at step ``k``; ``x_f(T)`` the
        one the controller holds after the last step. Shape ``(T + 1, n_x)``.
    objectives : numpy.ndarray
        ``V_N^0(x(k), x_f(k))``: the objective of the solved plan the step applied (NaN
        when it applied none: a fallback step).
    plan_u : numpy.ndarray
        The input sequence behind each step's input, shape ``(T, N, n_u)``: ``u0(0..N-1)``
        of a solved step, the candidate ``zeta`` at a step that fell back to it (not the
        plan the controller rejected), NaN at a step without one (policy, safe input).
    levels : numpy.ndarray
        Fallback level of each step (0 = solved; see :mod:`pgmpc_ros.core.pgmpc`).

    """

    states: np.ndarray
    inputs: np.ndarray
    stage_costs: np.ndarray
    centres: np.ndarray
    objectives: np.ndarray
    plan_u: np.ndarray
    levels: np.ndarray

    @property
    def steps(self) -> int:
        """Return the number of closed-loop steps ``T``."""
        return int(self.stage_costs.size)


def trace_pgmpc(controller, x0: np.ndarray, w: np.ndarray, steps: int) -> PGMPCTrace:
    """
    Run a :class:`~pgmpc_ros.core.pgmpc.PolicyGuidedMPC` on its model and record the trace.

    The run is :func:`~pgmpc_ros.core.closed_loop.simulate` (the plant is the model
    ``ocp.f``); the controller's solver is wrapped in a
    :class:`~pgmpc_ros.core.solver.RecordingSolver` for the run (restored afterwards) to
    read each step's ``Plan.objective``.

    Parameters
    ----------
    controller : PolicyGuidedMPC
        The controller (reset first).
    x0 : numpy.ndarray
        ``x(0)``.
    w : numpy.ndarray
        Step data, at least ``steps + N`` rows.
    steps : int
        Steps ``T``.

    Returns
    -------
    PGMPCTrace
        The run.

    """
    ocp = controller.ocp
    N = ocp.N
    centres = np.full((steps + 1, ocp.n_x), np.nan)
    objectives = np.full(steps, np.nan)
    plan_u = np.full((steps, N, ocp.n_u), np.nan)
    recorder = RecordingSolver(controller.solver)
    solves_before = 0

    def record(k: int, decision) -> None:
        nonlocal solves_before
        if decision.x_f is not None:
            centres[k] = decision.x_f
        plan = recorder.last if len(recorder.calls) > solves_before else None
        solves_before = len(recorder.calls)
        if decision.plan_u is not None:
            plan_u[k] = decision.plan_u
        # a solved step applies the last solve's plan; a fallback step's plan (the
        # candidate) has no V_N^0, whatever the solver returned and the controller rejected
        if decision.level in (SOLVED, RECENTRED) and plan is not None and plan.ok:
            objectives[k] = plan.objective

    inner, controller.solver = controller.solver, recorder
    try:
        run = simulate(ocp, controller, x0, w, steps, on_decision=record)
        if controller.x_f is not None:
            centres[steps] = controller.x_f
    finally:
        controller.solver = inner
    return PGMPCTrace(states=_frozen(run.states), inputs=_frozen(run.inputs),
                      stage_costs=_frozen(run.stage_costs), centres=_frozen(centres),
                      objectives=_frozen(objectives), plan_u=_frozen(plan_u),
                      levels=_frozen(run.levels, int))


@dataclass(frozen=True)
class CostDecreaseCheck:
    r"""
    The cost-decrease inequality along a run (paper, eq. cost_decrease).

    .. math::

        \gamma \bar V_N^0(x(k+1), x_f(k+1)) \le \bar V_N^0(x(k), x_f(k))
        - \ell(x(k), \kappa(k)) + \gamma^N d

    for ``k = 0..T-2``; ``margins[k]`` is the right side minus the left side.

    Attributes
    ----------
    margins : numpy.ndarray
        Per-step margin, shape ``(T - 1,)`` (NaN where a step has no solved plan).
    Vbar : numpy.ndarray
        ``Vbar_N^0(x(k), x_f(k))``, shape ``(T,)``.
    objective_gap : numpy.ndarray
        ``|Plan.objective - V_N(x, x_f, u0)|`` per step: whether the solver's objective is
        the paper's ``V_N`` evaluated on its own solution.
    d : float
        The ``d`` claimed.
    solved : numpy.ndarray
        Per step, whether the plan was solved at the first try (fallback level 0).
    scale : float
        Cost scale of the run, ``max(1, max |Vbar|)``, for relative tolerances.

    """

    margins: np.ndarray
    Vbar: np.ndarray
    objective_gap: np.ndarray
    d: float
    solved: np.ndarray
    scale: float

    @property
    def min_margin(self) -> float:
        """Return the smallest margin (NaN counts as a failure: -inf)."""
        return _min(self.margins)

    def holds(self, rtol: float = CHECK_RTOL) -> bool:
        """Return whether every step solved and every margin is ``>= -rtol * scale``."""
        return (bool(np.all(self.solved)) and self.min_margin >= -rtol * self.scale
                and float(np.max(self.objective_gap, initial=0.0)) <= rtol * self.scale)


def check_cost_decrease(ocp: EconomicOCP, policy: Policy, terminal: TerminalIngredients,
                        trace: PGMPCTrace, w: np.ndarray, d_claim: float,
                        end: Optional[int] = None) -> CostDecreaseCheck:
    r"""
    Evaluate the cost-decrease inequality at every step of a run.

    .. math::

        \gamma \bar V_N^0(x^+, x_f^+) \le \bar V_N^0(x, x_f) - \ell(x, \kappa(x, x_f))
        + \gamma^N d,

    with ``Vbar_N^0`` from :func:`Vbar_N0` and ``V_N^0`` the solver's objective.

    Parameters
    ----------
    ocp : EconomicOCP
        The problem the controller solved.
    policy : Policy
        The guiding policy.
    terminal : TerminalIngredients
        ``tau`` and ``rho`` the controller used (for ``V_N``).
    trace : PGMPCTrace
        The run (:func:`trace_pgmpc`).
    w : numpy.ndarray
        The whole step-data profile of the run.
    d_claim : float
        The ``d`` the inequality is checked with.
    end : int, optional
        Absolute truncation step of ``J_pi``; default :func:`tail_end`.

    Returns
    -------
    CostDecreaseCheck
        Per-step margins.

    """
    w = np.asarray(w, dtype=float).reshape(-1, ocp.n_w)
    T, N, gamma = trace.steps, ocp.N, ocp.gamma
    if end is None:
        end = tail_end(w.shape[0], T, N, gamma)
    vbar = np.array([Vbar_N0(ocp, policy, trace.objectives[k], trace.centres[k], w, k, end)
                     for k in range(T)])
    gap = np.array([
        abs(trace.objectives[k] - V_N(ocp, terminal, trace.states[k], trace.centres[k],
                                      trace.plan_u[k], w[k:k + N]))
        if np.isfinite(trace.objectives[k]) else np.inf for k in range(T)])
    margins = vbar[:-1] - trace.stage_costs[:-1] + gamma ** N * d_claim - gamma * vbar[1:]
    finite = vbar[np.isfinite(vbar)]
    scale = max(1.0, float(np.max(np.abs(finite), initial=0.0)))
    return CostDecreaseCheck(margins=_frozen(margins), Vbar=_frozen(vbar),
                             objective_gap=_frozen(gap), d=float(d_claim),
                             solved=_frozen(trace.levels == SOLVED, bool), scale=scale)


@dataclass(frozen=True)
class TransientBoundCheck:
    r"""
    The transient performance bound along a run (paper, eq. perf_bound).

    .. math::

        \sum_{k=0}^{T-1} \gamma^k \ell_\kappa(k, x) \le J_\pi(x)
        + \gamma^N \sum_{k=0}^{T-1} \gamma^k d

    for ``T = 1..steps``; ``margins[T-1]`` is the right side minus the left side.
    Optionally also the sharper inequality of the proof, whose left side does not drop the
    cost still to come:

    .. math::

        \sum_{k=0}^{T-1} \gamma^k \ell_\kappa(k, x) + \gamma^T \bar V_N^0(\psi(T; x))
        \le J_\pi(x) + \gamma^N \sum_{k=0}^{T-1} \gamma^k d.

    Attributes
    ----------
    margins : numpy.ndarray
        Per-``T`` margin, shape ``(steps,)``.
    tail_margins : numpy.ndarray
        Per-``T`` margin of the proof's inequality with ``gamma^T Vbar_N^0(psi(T))``, for
        ``T = 1..len(Vbar) - 1`` (empty when no ``Vbar`` was given).
    discounted_cost : numpy.ndarray
        ``sum_{k<T} gamma^k l_kappa(k)`` per ``T``.
    bound : numpy.ndarray
        ``J_pi(x) + gamma^N d sum_{k<T} gamma^k`` per ``T``.
    J_pi_x0 : float
        ``J_pi(x(0))`` (truncated at ``end``).
    d : float
        The ``d`` claimed.
    scale : float
        ``max(1, J_pi(x(0)))``, for relative tolerances.

    """

    margins: np.ndarray
    tail_margins: np.ndarray
    discounted_cost: np.ndarray
    bound: np.ndarray
    J_pi_x0: float
    d: float
    scale: float

    @property
    def min_margin(self) -> float:
        """Return the smallest margin of the bound (NaN counts as -inf)."""
        return _min(self.margins)

    @property
    def min_tail_margin(self) -> float:
        """Return the smallest margin of the proof's inequality (inf when not evaluated)."""
        return _min(self.tail_margins)

    def holds(self, rtol: float = CHECK_RTOL) -> bool:
        """Return whether every margin, of both inequalities, is ``>= -rtol * scale``."""
        return min(self.min_margin, self.min_tail_margin) >= -rtol * self.scale


def _min(values: np.ndarray) -> float:
    m = np.where(np.isnan(values), -np.inf, values)
    return float(np.min(m)) if m.size else float('inf')


def check_transient_bound(ocp: EconomicOCP, policy: Policy, x0: np.ndarray,
                          stage_costs: Sequence[float], w: np.ndarray, d_claim: float,
                          end: Optional[int] = None, Vbar: Optional[Sequence[float]] = None,
                          cost_shift: float = 0.0) -> TransientBoundCheck:
    r"""
    Evaluate the transient bound for every ``T`` along a run.

    .. math::

        \sum_{k=0}^{T-1} \gamma^k \ell_\kappa(k, x) \le J_\pi(x)
        + \gamma^N \sum_{k=0}^{T-1} \gamma^k d

    The paper proves it for a stage cost ``l >= 0``. A cost bounded below by ``-c`` (negative
    prices) is checked as the shifted cost ``l + c >= 0``, for which the paper's results
    hold; with ``J_pi`` summed to ``end`` that adds to every margin

    .. math::

        c \Big(\sum_{i=0}^{end-1} \gamma^i - \sum_{k=0}^{T-1} \gamma^k\Big) \ge 0,

    the shifted cost still to come after ``T`` that the bound drops. The proof's sharper
    inequality (with ``Vbar``) does not drop it and is the same for ``l`` and ``l + c``;
    so is the cost-decrease inequality (:func:`check_cost_decrease`).

    Parameters
    ----------
    ocp : EconomicOCP
        The problem (``gamma``, ``N``).
    policy : Policy
        The guiding policy.
    x0 : numpy.ndarray
        ``x(0)`` of the run.
    stage_costs : sequence of float
        ``l_kappa(k)`` of the run, ``k = 0..steps-1`` (any controller's run can be checked).
    w : numpy.ndarray
        The whole step-data profile.
    d_claim : float
        The ``d`` claimed.
    end : int, optional
        Absolute truncation step of ``J_pi``; default :func:`tail_end`.
    Vbar : sequence of float, optional
        ``Vbar_N^0(psi(k; x))`` along the run (:attr:`CostDecreaseCheck.Vbar`); given, the
        proof's sharper inequality is checked as well.
    cost_shift : float
        ``c >= 0`` with ``l + c >= 0`` on the input set (0: ``l >= 0``; for the energy
        example :func:`pgmpc_ros.energy.model.cost_shift`).

    Returns
    -------
    TransientBoundCheck
        Per-``T`` margins.

    """
    w = np.asarray(w, dtype=float).reshape(-1, ocp.n_w)
    costs = np.asarray(stage_costs, dtype=float).reshape(-1)
    T, gamma = costs.size, ocp.gamma
    if end is None:
        end = tail_end(w.shape[0], T, ocp.N, gamma)
    if not (math.isfinite(cost_shift) and cost_shift >= 0.0):
        raise ValueError(f'cost_shift must be finite and >= 0, got {cost_shift}')
    discount = gamma ** np.arange(T)
    lhs = np.cumsum(discount * costs)
    j0 = J_pi_at(ocp, policy, np.asarray(x0, float), w, 0, end)
    rhs = j0 + gamma ** ocp.N * d_claim * np.cumsum(discount)
    to_come = cost_shift * (float(np.sum(gamma ** np.arange(end))) - np.cumsum(discount))
    tail = np.empty(0)
    if Vbar is not None:
        vbar = np.asarray(Vbar, dtype=float).reshape(-1)[:T + 1]
        n = vbar.size - 1
        tail = rhs[:n] - lhs[:n] - gamma ** np.arange(1, n + 1) * vbar[1:]
    shifted_j0 = float(j0) + cost_shift * float(np.sum(gamma ** np.arange(end)))
    return TransientBoundCheck(margins=_frozen(rhs - lhs + to_come),
                               tail_margins=_frozen(tail), discounted_cost=_frozen(lhs),
                               bound=_frozen(rhs), J_pi_x0=float(j0), d=float(d_claim),
                               scale=max(1.0, abs(float(j0)), abs(shifted_j0)))
