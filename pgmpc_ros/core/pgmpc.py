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
Policy-guided MPC (paper, sections II-C and III).

The closed loop of the pair ``z = (x, x_f)`` (paper, eq. (x,x_f)_cl):

.. math::

    x_f(0) &= \phi_\pi(N; x(0)), \\
    \kappa(x, x_f) &= u^0(0; x, x_f), \\
    x^+ &= f(x, \kappa(x, x_f)), \\
    x_f^+ &= f\bigl(x^0(N), \pi(x^0(N))\bigr), \quad
    x^0(N) = \hat\phi(N; x, \mathbf{u}^0(x, x_f)), \\
    \zeta(z) &= \bigl(u^0(1; z), \dots, u^0(N-1; z), \pi(x^0(N))\bigr).

:func:`x_f0` gives ``x_f(0)``, :meth:`PolicyGuidedMPC.step` the first optimal input
``kappa``, :func:`x_f_update` the next centre from the optimal trajectory and
:func:`zeta` the candidate.

Each function takes the step data window ``w`` of the solve: ``w[j] = w(k + j)``,
``j = 0..N``; the row ``w[N]`` is the data of step ``k + N`` where ``pi(x0(N))`` acts.
"""

from dataclasses import dataclass
import math
import time
from typing import Callable, Optional, Tuple

import numpy as np

from pgmpc_ros.core.policy import phi_pi, Policy
from pgmpc_ros.core.problem import (balance_rhs_sequence, EconomicOCP, exact_input,
                                    input_sequence_violation, input_violation,
                                    state_sequence_violation, state_violation,
                                    TerminalIngredients)
from pgmpc_ros.core.solver import HorizonSolver, Plan, reset_solver
from pgmpc_ros.core.terminal import terminal_distance

# Fallback levels, in the order they are tried (see PolicyGuidedMPC.step).
SOLVED, RECENTRED, CANDIDATE, POLICY, SAFE = 0, 1, 2, 3, 4
FALLBACK_NAMES = ('solved', 'recentred', 'candidate', 'policy', 'safe')

#: Round-off allowed between a solved plan and the constraints it satisfies: for its inputs
#: and for its first predicted state, the one the applied input leads to (the safety
#: filter's ``STATE_TOL`` on the next state is the same figure).
FEASIBILITY_TOL = 1e-6
#: Residual of one dynamics row a solver may leave, relative to the states' magnitude: the
#: production solver's relative feasibility tolerance (Clarabel's ``tol_feas``). Predicting
#: a plan's states again from its inputs adds these residuals up along the horizon
#: (:func:`prediction_tolerance`): on the default scenario and on random price profiles the
#: re-predicted states of optimal plans drift from the solver's by up to 5e-10 of their
#: magnitude per step (1.5e-5 kWh at the end of a 48-step plan with ``x2`` near 3.4e4),
#: enough to take a state the solver keeps 1.1e-7 out of ``X`` to 1.1e-6 out.
PREDICTION_RTOL = 1e-8

#: Solver statuses after which the terminal region is re-centred (it may be unreachable).
#: Other failures (time limit, solver error, non-finite result) go to the candidate at once.
INFEASIBLE_STATUSES = ('infeasible', 'infeasible_inaccurate')


def x_f0(ocp: EconomicOCP, policy: Policy, x: np.ndarray, w: np.ndarray) -> np.ndarray:
    r"""
    Return the initial centre ``x_f(0)``: the policy rolled out ``N`` steps from ``x(0)``.

    .. math::

        x_f(0) := \phi_\pi(N; x(0))

    Parameters
    ----------
    ocp : EconomicOCP
        Gives ``f`` and ``N``.
    policy : Policy
        The guiding policy ``pi``.
    x : numpy.ndarray
        The state ``x(0)``.
    w : numpy.ndarray
        Step data ``w(k..k+N-1)`` (more rows are ignored).

    Returns
    -------
    numpy.ndarray
        ``phi_pi(N; x)``.

    """
    states, _ = phi_pi(ocp, policy, x, np.asarray(w, float).reshape(-1, ocp.n_w)[:ocp.N])
    return states[ocp.N]


def x_f_update(ocp: EconomicOCP, policy: Policy, x0_N: np.ndarray, w_N: np.ndarray,
               pi_N: Optional[np.ndarray] = None) -> np.ndarray:
    r"""
    Return the next centre from the last predicted state of the optimal trajectory.

    .. math::

        x_f^+ := f\bigl(x^0(N), \pi(x^0(N))\bigr)

    (paper, eq. (x,x_f)_cl): one policy step from ``x0(N)``, not from the old ``x_f``.

    Parameters
    ----------
    ocp : EconomicOCP
        Gives ``f``.
    policy : Policy
        The guiding policy.
    x0_N : numpy.ndarray
        The last predicted state ``x0(N)`` of the optimal trajectory (not the old ``x_f``).
    w_N : numpy.ndarray
        Step data ``w(k + N)``.
    pi_N : numpy.ndarray, optional
        ``pi(x0(N))`` when the caller has it already.

    Returns
    -------
    numpy.ndarray
        The centre for the next step.

    """
    if pi_N is None:
        pi_N = policy(x0_N, w_N)
    return np.asarray(ocp.f(x0_N, pi_N, w_N), dtype=float)


def zeta(policy: Policy, u0: np.ndarray, x0_N: np.ndarray, w_N: np.ndarray,
         pi_N: Optional[np.ndarray] = None) -> np.ndarray:
    r"""
    Return the candidate input sequence for the next step (paper, eq. warm_start).

    .. math::

        \zeta(z) := \Bigl(u^0(1; z), \dots, u^0(N-1; z),
        \pi\bigl(\hat\phi(N; x, \mathbf{u}^0(z))\bigr)\Bigr)

    It is in ``U_N(z+)`` in the nominal case (paper, Lemma 1), so it serves as warm start
    and as the first fallback.

    Parameters
    ----------
    policy : Policy
        The guiding policy.
    u0 : numpy.ndarray
        Optimal inputs ``u0(0..N-1)``, shape ``(N, n_u)``.
    x0_N : numpy.ndarray
        ``x0(N)``.
    w_N : numpy.ndarray
        Step data ``w(k + N)``.
    pi_N : numpy.ndarray, optional
        ``pi(x0(N))`` when the caller has it already (the controller computes it once for
        ``zeta`` and :func:`x_f_update`).

    Returns
    -------
    numpy.ndarray
        The shifted input sequence, shape ``(N, n_u)``.

    """
    if pi_N is None:
        pi_N = policy(x0_N, w_N)
    out = np.empty(np.shape(u0))
    out[:-1] = u0[1:]
    out[-1] = pi_N
    return out


def predict(ocp: EconomicOCP, x: np.ndarray, u: np.ndarray, w: np.ndarray) -> np.ndarray:
    r"""
    Return the predicted states ``phi_hat(j; x, u)``, ``j = 0..len(u)``.

    .. math::

        \hat\phi(0; x, \mathbf{u}) = x, \qquad
        \hat\phi(j + 1; x, \mathbf{u}) = f\bigl(\hat\phi(j; x, \mathbf{u}), u(j), w(j)\bigr),

    shape ``(len(u) + 1, n_x)``. A problem with a
    :class:`~pgmpc_ros.core.problem.LinearStructure` (``f(x, u) = A x + B u``) is predicted
    with its matrices, in one pass when ``A = I`` (``x + sum_{i<j} B u(i)``, a cumulative
    sum): equal to the recursion through ``f`` up to rounding, and more than ten times
    faster than N Python calls of ``f`` (it runs on every plan the controller checks).
    """
    states = np.empty((len(u) + 1, ocp.n_x))
    states[0] = x
    linear = ocp.linear
    if linear is None:
        for j, u_j in enumerate(u):
            states[j + 1] = ocp.f(states[j], u_j, w[j])
        return states
    steps = np.asarray(u, dtype=float).reshape(len(u), ocp.n_u) @ linear.B.T
    if linear.integrator:
        states[1:] = steps
        return states.cumsum(axis=0, out=states)
    for j, step in enumerate(steps):
        states[j + 1] = linear.A @ states[j] + step
    return states


def prediction_tolerance(states: np.ndarray) -> np.ndarray:
    r"""
    Return the round-off allowed on each predicted state ``phi_hat(j)``, ``j = 1..n``.

    .. math::

        \epsilon_j = \epsilon_{feas} + (j - 1)\, \epsilon_{rel}
        \max\bigl(1, \max_{k} \|\hat\phi(k)\|_\infty\bigr)

    with :data:`FEASIBILITY_TOL` as :math:`\epsilon_{feas}` and :data:`PREDICTION_RTOL`
    as :math:`\epsilon_{rel}`. The first predicted state, the one the applied input
    leads to, keeps :data:`FEASIBILITY_TOL`; each later one may carry one more solver
    residual of the dynamics, scaled with the magnitude of the states, as re-predicting
    a solved plan from its inputs adds them up.

    Parameters
    ----------
    states : numpy.ndarray
        ``phi_hat(0..n)``, shape ``(n + 1, n_x)``, finite.

    Returns
    -------
    numpy.ndarray
        ``epsilon_1..epsilon_n``, shape ``(n,)``.

    """
    scale = max(1.0, float(np.max(np.abs(states))))
    return FEASIBILITY_TOL + (PREDICTION_RTOL * scale) * np.arange(states.shape[0] - 1)


def in_U_N(ocp: EconomicOCP, x: np.ndarray, u: np.ndarray, w: np.ndarray,
           x_f: Optional[np.ndarray], tau: Optional[float]) -> bool:
    r"""
    Return whether ``u`` is in ``U_N(x, x_f)`` up to round-off.

    .. math::

        \mathcal{U}_N(x, x_f) := \{\mathbf{u} \in U^N :
        \hat\phi(k; x, \mathbf{u}) \in X, \ k = 1..N-1, \
        \hat\phi(N; x, \mathbf{u}) \in X_f(x_f)\}

    The inputs within :data:`FEASIBILITY_TOL` of ``U``; each predicted state
    ``phi_hat(j)`` within ``epsilon_j`` (:func:`prediction_tolerance`) of ``X``; with a
    centre, ``|phi_hat(N) - x_f| - tau`` at most ``epsilon_N``. False for a plan that is
    not finite or of the wrong shape. This is the controllers' one check of a solved plan
    and of the candidate: an optimal plan is not rejected over the residuals its
    re-prediction adds up, and the first state, where the applied input leads, is held to
    :data:`FEASIBILITY_TOL`.
    """
    last = _within_feasibility_tol(ocp, x, u, w)
    if last is not None:
        terminal = -math.inf if x_f is None else terminal_distance(ocp, last, x_f) - tau
        if terminal <= FEASIBILITY_TOL:
            return True     # the common case: no tolerance to grow
    if not input_sequence_violation(ocp, u, w) <= FEASIBILITY_TOL:  # False for NaN, inf
        return False
    states = predict(ocp, x, u, w)
    X = states[1:]
    excess = np.maximum(ocp.x_lb - X, X - ocp.x_ub)
    terminal = -math.inf if x_f is None else terminal_distance(ocp, states[-1], x_f) - tau
    if excess.max() <= FEASIBILITY_TOL and terminal <= FEASIBILITY_TOL:
        return True     # the common case: no tolerance to grow (False for NaN, inf)
    if not (np.isfinite(states).all() and terminal == terminal):   # not finite, NaN centre
        return False
    tol = prediction_tolerance(states)
    return bool((excess.max(axis=1) <= tol).all() and terminal <= tol[-1])


def _within_feasibility_tol(ocp: EconomicOCP, x: np.ndarray, u,
                            w: np.ndarray) -> Optional[np.ndarray]:
    """
    Return ``phi_hat(N)`` when ``u`` and its prediction keep :data:`FEASIBILITY_TOL`, else None.

    :func:`in_U_N`'s common case in one pass over the plan, for a problem whose states
    integrate the inputs and whose bounds are finite (``ocp.plan_bounds``): the inputs and
    the predicted states side by side, row ``j`` holding ``u(j)`` and ``phi_hat(j + 1)``
    (the states summed as :func:`predict` sums them, to the same bits), against the bounds
    of both at once, and each stage's balance ``E u(j) = e + D w(j)``. None also for any
    other problem, a plan of another shape and one that is not finite: :func:`in_U_N`
    then checks it in full.
    """
    bounds, linear = ocp.plan_bounds, ocp.linear
    U = np.asarray(u, dtype=float)
    if (bounds is None or linear is None or not linear.integrator or U.ndim != 2
            or U.shape[1] != ocp.n_u):
        return None
    n_u = ocp.n_u
    plan = np.empty((U.shape[0], n_u + ocp.n_x))
    plan[:, :n_u] = U
    X = plan[:, n_u:]
    X[:] = U @ linear.B.T
    X[0] += x
    X.cumsum(axis=0, out=X)
    if not np.maximum(bounds[0] - plan, plan - bounds[1]).max() <= FEASIBILITY_TOL:
        return None     # False for NaN, inf
    if ocp.E.shape[0]:
        rhs = balance_rhs_sequence(ocp, w, U.shape[0])
        if not np.abs(U @ ocp.E.T - rhs).max() <= FEASIBILITY_TOL:
            return None
    return X[-1]


def plan_violation(ocp: EconomicOCP, x: np.ndarray, u: np.ndarray, w: np.ndarray,
                   x_f: Optional[np.ndarray], tau: Optional[float]) -> float:
    r"""
    Return how far ``u`` is from ``U_N(x, x_f)`` (0 when it is a member).

    .. math::

        \mathcal{U}_N(x, x_f) := \{\mathbf{u} \in U^N :
        \hat\phi(k; x, \mathbf{u}) \in X, \ k = 1..N-1, \
        \hat\phi(N; x, \mathbf{u}) \in X_f(x_f)\}

    The worst of: input bounds and equalities, the state bounds along the prediction
    (``k = 1..N``) and, with a centre, the terminal distance beyond ``tau``; without a
    centre (standard MPC) the terminal condition is the state bounds only. An absolute
    figure for reports and tests; the controllers decide with :func:`in_U_N`, whose
    tolerance grows along the prediction.
    """
    states = predict(ocp, x, u, w)
    worst = max(input_sequence_violation(ocp, u, w),
                state_sequence_violation(ocp, states[1:]))
    if x_f is not None:
        worst = max(worst, terminal_distance(ocp, states[-1], x_f) - tau)
    return worst


@dataclass(frozen=True)
class Decision:
    """
    What a controller decided at one step.

    Attributes
    ----------
    u : numpy.ndarray
        The input to apply.
    level : int
        How it was obtained: SOLVED, RECENTRED, CANDIDATE, POLICY or SAFE.
    status : str
        The solver's status of the last solve tried ('' when nothing was solved).
    solve_s : float
        Wall time spent in solver calls this step.
    plan_u, plan_x : numpy.ndarray or None
        The input and state prediction behind ``u`` (None for POLICY and SAFE).
    x_f : numpy.ndarray or None
        The centre the solve used (PG-MPC only).
    x_f_next : numpy.ndarray or None
        The centre for the next step (PG-MPC only).
    terminal_distance : float
        ``|x0(N) - x_f|`` of the plan (NaN without a centre).
    terminal_slack : float
        ``|x0(N) - x_f| - tau`` when the plan ends outside ``X_f(x_f)`` by more than
        ``FEASIBILITY_TOL``, else 0: positive only with a soft terminal constraint, and then
        the paper's guarantees do not hold for this step.

    """

    u: np.ndarray
    level: int
    status: str
    solve_s: float
    plan_u: Optional[np.ndarray] = None
    plan_x: Optional[np.ndarray] = None
    x_f: Optional[np.ndarray] = None
    x_f_next: Optional[np.ndarray] = None
    terminal_distance: float = float('nan')
    terminal_slack: float = 0.0


class PolicyGuidedMPC:
    """
    The PG-MPC controller ``kappa(x, x_f) = u0(0; x, x_f)`` with its centre ``x_f``.

    The state of the controller is the centre ``x_f`` and the candidate ``zeta``. When a
    solve fails the controller falls back, in order: re-centre ``x_f = phi_pi(N; x)`` and
    solve again (the terminal region may have become unreachable after a disturbance); the
    candidate ``zeta`` if it is still in ``U_N(x, x_f)`` from the current state; ``pi(x)``;
    the problem's safe input.

    Parameters
    ----------
    ocp : EconomicOCP
        The problem.
    policy : Policy
        The guiding policy ``pi``.
    solver : HorizonSolver
        A solver built with terminal ingredients.
    terminal : TerminalIngredients
        ``tau`` and ``rho``.
    safe_input : callable, optional
        ``safe_input(x, w) -> u``: the last resort (e.g. grid only).

    """

    name = 'pgmpc'

    def __init__(self, ocp: EconomicOCP, policy: Policy, solver: HorizonSolver,
                 terminal: TerminalIngredients,
                 safe_input: Optional[Callable[[np.ndarray, np.ndarray], np.ndarray]] = None):
        self.ocp = ocp
        self.policy = policy
        self.solver = solver
        self.terminal = terminal
        self.safe_input = safe_input
        self.x_f: Optional[np.ndarray] = None
        self.candidate: Optional[np.ndarray] = None
        self.recentre_count = 0
        self._started = False

    def reset(self) -> None:
        """Forget the centre, the candidate and the solver's past: start as at ``k = 0``."""
        self._forget()
        self._started = False
        reset_solver(self.solver)

    def set_terminal(self, terminal: TerminalIngredients) -> None:
        """Change ``tau`` and ``rho`` from the next solve on."""
        self.terminal = terminal
        self.solver.set_terminal(terminal)

    def step(self, x: np.ndarray, w: np.ndarray) -> Decision:
        """
        Decide the input for state ``x`` given the data window ``w(k..k+N)``.

        The chain: solve with the centre ``x_f``; if the solver reports the problem
        infeasible, re-centre ``x_f = phi_pi(N; x)`` (counted in ``recentre_count``) and
        solve again; when no usable plan results (failure, time limit, exception,
        non-finite or constraint-violating result) apply the candidate ``zeta`` if it is
        in ``U_N(x, x_f)`` for the centre it was built for; else ``pi(x)`` if it is
        admissible; else the safe input (without one, a ``ValueError``: an inadmissible
        input is never returned). A centre computed from the current state after
        the first step (after a fallback to ``pi``) also counts as a re-centring.

        Parameters
        ----------
        x : numpy.ndarray
            Current state.
        w : numpy.ndarray
            Step data, shape ``(N + 1, n_w)``.

        Returns
        -------
        Decision
            The input, how it was obtained and the centre for the next step.

        """
        ocp, N = self.ocp, self.ocp.N
        x = np.asarray(x, dtype=float)
        w = np.asarray(w, dtype=float).reshape(-1, ocp.n_w)
        if w.shape[0] < N + 1:
            raise ValueError(f'PG-MPC needs {N + 1} rows of step data, got {w.shape[0]}')
        level = SOLVED
        fresh = self.x_f is None
        if fresh:
            self.x_f = self._centre(x, w)
            if self._started and self.x_f is not None:
                self.recentre_count += 1
                level = RECENTRED
        self._started = True
        centre_of_candidate = self.x_f
        plan, status, solve_s = self._solve(x, w, self.x_f, self.candidate)
        if plan is None and not fresh and status in INFEASIBLE_STATUSES:
            centre = self._centre(x, w)
            if centre is not None:
                self.x_f = centre
                self.recentre_count += 1
                plan, status, more_s = self._solve(x, w, self.x_f, None)
                solve_s += more_s
                level = RECENTRED
        if plan is not None:
            return self._accept(plan.u, plan.x, level, status, solve_s, w)
        if self.candidate is not None and centre_of_candidate is not None:
            if in_U_N(ocp, x, self.candidate, w, centre_of_candidate, self.terminal.tau):
                self.x_f = centre_of_candidate
                return self._accept(self.candidate, predict(ocp, x, self.candidate, w),
                                    CANDIDATE, status, solve_s, w)
        return self._without_plan(x, w, status, solve_s)

    def _forget(self) -> None:
        self.x_f = None
        self.candidate = None

    def _centre(self, x: np.ndarray, w: np.ndarray) -> Optional[np.ndarray]:
        """Return ``phi_pi(N; x)``, or None when ``x`` or the policy gives no finite centre."""
        if x.shape != (self.ocp.n_x,) or not np.all(np.isfinite(x)):
            return None
        try:
            centre = np.asarray(x_f0(self.ocp, self.policy, x, w), dtype=float)
        except Exception:  # a faulty policy must not take the controller down
            return None
        return centre if centre.shape == x.shape and np.all(np.isfinite(centre)) else None

    def _solve(self, x: np.ndarray, w: np.ndarray, x_f: Optional[np.ndarray],
               warm_u: Optional[np.ndarray]) -> Tuple[Optional[Plan], str, float]:
        """Return ``(plan, status, seconds)``; ``plan`` is None unless it is usable."""
        if x_f is None:
            return None, 'no_centre', 0.0
        plan, status, solve_s = _try_solve(self.solver, x, w[:self.ocp.N], x_f, warm_u)
        if plan is not None and not _plan_usable(self.ocp, x, plan, w):
            return None, f'rejected_{plan.status}', solve_s
        return plan, status, solve_s

    def _accept(self, u_plan: np.ndarray, x_plan: np.ndarray, level: int, status: str,
                solve_s: float, w: np.ndarray) -> Decision:
        ocp = self.ocp
        x0_N, w_N = x_plan[ocp.N], w[ocp.N]
        x_f_used = self.x_f
        try:
            pi_N = np.asarray(self.policy(x0_N, w_N), dtype=float)
            if pi_N.shape != (ocp.n_u,):
                raise ValueError(f'pi(x0(N)) has shape {pi_N.shape}')
            self.x_f = x_f_update(ocp, self.policy, x0_N, w_N, pi_N)
            self.candidate = zeta(self.policy, u_plan, x0_N, w_N, pi_N)
        except Exception:  # a faulty policy: re-centre at the next step
            self._forget()
        # the sum of a few numbers is finite iff each is (or they overflow: re-centre too)
        if (self.x_f is None or self.x_f.shape != (ocp.n_x,)
                or not math.isfinite(sum(self.x_f.tolist()) + sum(pi_N.tolist()))):
            self._forget()
        distance = terminal_distance(ocp, x0_N, x_f_used)
        slack = distance - self.terminal.tau
        return Decision(u=applied_input(ocp, u_plan[0], w[0]), level=level, status=status,
                        solve_s=solve_s, plan_u=u_plan, plan_x=x_plan, x_f=x_f_used,
                        x_f_next=self.x_f, terminal_distance=distance,
                        terminal_slack=slack if slack > FEASIBILITY_TOL else 0.0)

    def _without_plan(self, x, w, status, solve_s) -> Decision:
        """Apply ``pi(x)`` (or the safe input) and re-centre at the next step."""
        u, level = _policy_or_safe(self.ocp, self.policy, self.safe_input, x, w[0])
        self._forget()
        return Decision(u=u, level=level, status=status, solve_s=solve_s)


def _policy_or_safe(ocp: EconomicOCP, policy: Policy, safe_input, x: np.ndarray,
                    w_k: np.ndarray) -> Tuple[np.ndarray, int]:
    """
    Return ``(pi(x), POLICY)`` if it is admissible, else ``(safe_input(x, w_k), SAFE)``.

    Without a ``safe_input`` an inadmissible ``pi(x)`` (outside ``U``, a next state outside
    ``X``, NaN, or a policy that raised) is an error: a controller must not hand it on.
    """
    u = _call_policy(policy, x, w_k)
    if _admissible(ocp, x, u, w_k):
        return u, POLICY
    if safe_input is None:
        raise ValueError(f'pi(x) = {u.tolist()} is not admissible at x = {x.tolist()} and '
                         'the controller has no safe_input')
    return np.asarray(safe_input(x, w_k), dtype=float), SAFE


def applied_input(ocp: EconomicOCP, u: np.ndarray, w_k: np.ndarray) -> np.ndarray:
    """
    Return a solved input without its round-off, as it is applied.

    :func:`~pgmpc_ros.core.problem.exact_input` puts it in ``U`` to float precision, so
    that the final check :func:`~pgmpc_ros.core.safety.safe_command` passes it unchanged
    (the ROS node applies that check; the core loop then equals it bit for bit). When no
    input of ``U`` is that near (not expected of a plan within ``FEASIBILITY_TOL`` of
    ``U_N``), the input clipped to its bounds, which the final check then replaces.
    """
    exact = exact_input(ocp, u, w_k)
    if exact is not None:
        return exact
    return np.clip(np.asarray(u, dtype=float), ocp.u_lb, ocp.u_ub)


def _try_solve(solver: HorizonSolver, x: np.ndarray, w: np.ndarray, x_f: Optional[np.ndarray],
               warm_u: Optional[np.ndarray]) -> Tuple[Optional[Plan], str, float]:
    """Call ``solver.solve``; return ``(plan or None, status, seconds)``, never raise."""
    start = time.perf_counter()
    try:
        if x_f is None:
            plan = solver.solve(x, w)
        else:
            plan = solver.solve(x, w, x_f, warm_u=warm_u)
    except Exception as exc:  # a failing solver is a fallback, not a crash
        first = f'{type(exc).__name__}: {exc}'.splitlines()[0]
        return None, f'solver_exception: {first}', time.perf_counter() - start
    return (plan if plan.ok else None), str(plan.status), float(plan.solve_s)


def _plan_usable(ocp: EconomicOCP, x: np.ndarray, plan: Plan, w: np.ndarray) -> bool:
    """Return whether a solved plan is finite, has the right shape and keeps the constraints."""
    N = ocp.N
    u, xs = np.asarray(plan.u, dtype=float), np.asarray(plan.x, dtype=float)
    if u.shape != (N, ocp.n_u) or xs.shape != (N + 1, ocp.n_x) or not np.isfinite(xs).all():
        return False
    return in_U_N(ocp, x, u, w, None, None)    # u finite: checked there


def _call_policy(policy: Policy, x: np.ndarray, w_k: np.ndarray) -> np.ndarray:
    """Return ``pi(x)`` as a float array, NaN when the policy raises."""
    try:
        return np.asarray(policy(x, w_k), dtype=float)
    except Exception:  # a faulty policy gives the safe input instead
        return np.array([np.nan])


def _admissible(ocp: EconomicOCP, x: np.ndarray, u: np.ndarray, w_k: np.ndarray) -> bool:
    if u.shape != (ocp.n_u,) or not np.all(np.isfinite(u)):
        return False
    if x.shape != (ocp.n_x,) or not np.all(np.isfinite(x)):
        return False
    x_next = np.asarray(ocp.f(x, u, w_k), dtype=float)
    return bool(np.all(np.isfinite(x_next)) and input_violation(ocp, u, w_k) <= FEASIBILITY_TOL
                and state_violation(ocp, x_next) <= FEASIBILITY_TOL)


class StandardMPC:
    """
    Standard economic MPC: same horizon and constraints, no terminal ingredients.

    Parameters
    ----------
    ocp : EconomicOCP
        The problem.
    solver : HorizonSolver
        A solver built without terminal ingredients.
    fallback : Policy
        Applied when a solve fails (e.g. the guiding policy), if admissible.
    safe_input : callable, optional
        ``safe_input(x, w) -> u``: applied when the fallback's input is not admissible
        (without it, that is an error, as for :class:`PolicyGuidedMPC`).

    """

    name = 'mpc'

    def __init__(self, ocp: EconomicOCP, solver: HorizonSolver, fallback: Policy,
                 safe_input: Optional[Callable[[np.ndarray, np.ndarray], np.ndarray]] = None):
        self.ocp = ocp
        self.solver = solver
        self.fallback = fallback
        self.safe_input = safe_input

    def reset(self) -> None:
        """Forget the solver's past (standard MPC itself keeps no state between steps)."""
        reset_solver(self.solver)

    def step(self, x: np.ndarray, w: np.ndarray) -> Decision:
        """Solve from ``x`` over ``w(k..k+N-1)`` and return the first input."""
        w = np.asarray(w, dtype=float).reshape(-1, self.ocp.n_w)
        x = np.asarray(x, float)
        plan, status, solve_s = _try_solve(self.solver, x, w[:self.ocp.N], None, None)
        if plan is not None and _plan_usable(self.ocp, x, plan, w):
            return Decision(u=applied_input(self.ocp, plan.u[0], w[0]), level=SOLVED,
                            status=status, solve_s=solve_s, plan_u=plan.u, plan_x=plan.x)
        u, level = _policy_or_safe(self.ocp, self.fallback, self.safe_input, x, w[0])
        return Decision(u=u, level=level, status=status, solve_s=solve_s)


class PolicyController:
    """The guiding policy applied directly: ``u = pi(x)``."""

    name = 'policy'

    def __init__(self, policy: Policy):
        self.policy = policy

    def reset(self) -> None:
        """Do nothing: the policy keeps no state."""

    def step(self, x: np.ndarray, w: np.ndarray) -> Decision:
        """Return ``pi(x)`` for the data ``w(k)`` in the first row of ``w``."""
        w = np.atleast_2d(np.asarray(w, dtype=float))
        return Decision(u=np.asarray(self.policy(np.asarray(x, float), w[0]), float),
                        level=POLICY, status='', solve_s=0.0)
