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
Closed-loop simulation of a controller on a plant, and the full-horizon optimum.

The plant defaults to the model ``ocp.f``; the model-mismatch study passes another one.
"""

from dataclasses import dataclass, replace
import time
from typing import Callable, Optional

import numpy as np

from pgmpc_ros.core.pgmpc import applied_input, Decision
from pgmpc_ros.core.problem import (EconomicOCP, input_sequence_violation,
                                    state_sequence_violation)

ProgressHook = Optional[Callable[[int], None]]
DecisionHook = Optional[Callable[[int, Decision], None]]


@dataclass(frozen=True)
class ClosedLoopResult:
    """
    A closed-loop run (or the optimal open-loop trajectory).

    Attributes
    ----------
    name : str
        Controller name (``optimum``, ``pgmpc``, ``mpc``, ``policy``).
    states : numpy.ndarray
        ``x(0..T)``, shape ``(T + 1, n_x)``.
    inputs : numpy.ndarray
        ``u(0..T-1)``, shape ``(T, n_u)``.
    stage_costs : numpy.ndarray
        ``l(x(k), u(k))``, shape ``(T,)``.
    total_cost : float
        ``sum_k l(x(k), u(k))`` (undiscounted: what the site pays).
    max_violation : float
        Largest violation of any input or state constraint over the run.
    solve_s : numpy.ndarray
        Per-step solver wall time (empty when nothing is solved per step).
    levels : numpy.ndarray
        Per-step fallback level (see :mod:`pgmpc_ros.core.pgmpc`).
    centres : numpy.ndarray or None
        ``x_f(k)`` used at each step (PG-MPC only).
    wall_s : float
        Wall time of the whole run.
    cpu_s : float
        CPU time of the process (all its threads) over the run.

    """

    name: str
    states: np.ndarray
    inputs: np.ndarray
    stage_costs: np.ndarray
    total_cost: float
    max_violation: float
    solve_s: np.ndarray
    levels: np.ndarray
    centres: Optional[np.ndarray]
    wall_s: float
    cpu_s: float

    @property
    def solve_ms_p50(self) -> Optional[float]:
        """Return the median per-step solve time in ms (None when nothing was solved)."""
        return float(np.median(self.solve_s) * 1e3) if self.solve_s.size else None


def trajectory_violation(ocp: EconomicOCP, states: np.ndarray, inputs: np.ndarray,
                         w: np.ndarray) -> float:
    """
    Return the largest input or state constraint violation along a trajectory.

    Row ``k`` of ``w`` is the data of input ``k``, whose balance is ``E u = e + D w(k)``.
    """
    return max(input_sequence_violation(ocp, inputs, w),
               state_sequence_violation(ocp, states))


def simulate(ocp: EconomicOCP, controller, x0: np.ndarray, w: np.ndarray, steps: int,
             plant: Optional[Callable] = None, progress: ProgressHook = None,
             on_decision: DecisionHook = None) -> ClosedLoopResult:
    """
    Run ``controller`` in closed loop for ``steps`` steps.

    Parameters
    ----------
    ocp : EconomicOCP
        The model; ``ocp.f`` is also the plant unless ``plant`` is given.
    controller : object
        Has ``name``, ``reset()`` and ``step(x, w_window) -> Decision``.
    x0 : numpy.ndarray
        Initial state.
    w : numpy.ndarray
        Step data, at least ``steps + N`` rows (rows beyond are ignored).
    steps : int
        Number of closed-loop steps.
    plant : callable, optional
        ``plant(k, x, u, w_k) -> x+``; defaults to ``ocp.f(x, u, w_k)``.
    progress : callable, optional
        Called with the step index after each step.
    on_decision : callable, optional
        ``on_decision(k, decision)``, called with each step's :class:`Decision` right after
        the controller returned it (before the plant moves): for callers that need more of
        a step than the result keeps (the theory trace, a recording solver's last plan).

    Returns
    -------
    ClosedLoopResult
        The run.

    """
    w = np.asarray(w, dtype=float).reshape(-1, ocp.n_w)
    N = ocp.N
    if w.shape[0] < steps + N:
        raise ValueError(f'need {steps + N} rows of step data, got {w.shape[0]}')
    states = np.empty((steps + 1, ocp.n_x))
    inputs = np.empty((steps, ocp.n_u))
    costs = np.empty(steps)
    solve_s = []
    levels = np.empty(steps, dtype=int)
    centres = []
    states[0] = x0
    controller.reset()
    start, cpu_start = time.perf_counter(), time.process_time()
    for k in range(steps):
        decision: Decision = controller.step(states[k], w[k:k + N + 1])
        if on_decision is not None:
            on_decision(k, decision)
        inputs[k] = decision.u
        levels[k] = decision.level
        if decision.status:
            solve_s.append(decision.solve_s)
        if decision.x_f is not None:
            centres.append(decision.x_f)
        costs[k] = float(ocp.l(states[k], inputs[k], w[k]))
        if plant is None:
            states[k + 1] = ocp.f(states[k], inputs[k], w[k])
        else:
            states[k + 1] = plant(k, states[k], inputs[k], w[k])
        if progress is not None:
            progress(k)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    return ClosedLoopResult(
        name=controller.name, states=states, inputs=inputs, stage_costs=costs,
        total_cost=float(costs.sum()),
        max_violation=trajectory_violation(ocp, states, inputs, w),
        solve_s=np.array(solve_s), levels=levels,
        centres=np.array(centres) if len(centres) == steps else None, wall_s=wall,
        cpu_s=cpu)


def full_horizon_optimum(ocp: EconomicOCP, x0: np.ndarray, w: np.ndarray, steps: int,
                         solver_factory: Callable) -> ClosedLoopResult:
    """
    Solve the whole episode as one program: the benchmark of the paper's table.

    It is the standard MPC problem with horizon ``steps`` solved once from ``x0``
    (no terminal ingredients; the final state is free within ``X``), undiscounted
    whatever ``ocp.gamma`` is: it is the least total cost ``sum l`` of the episode, the
    figure every closed loop's total is compared with. With ``gamma < 1`` the discounted
    program's optimum is not that (its undiscounted total can be above a closed loop's).

    Parameters
    ----------
    ocp : EconomicOCP
        The problem (its ``N`` is replaced by ``steps``).
    x0 : numpy.ndarray
        Initial state.
    w : numpy.ndarray
        Step data, at least ``steps`` rows.
    steps : int
        Episode length.
    solver_factory : callable
        ``solver_factory(ocp) -> HorizonSolver`` (for example
        :func:`pgmpc_ros.solvers.factory.optimum_solver`).

    Returns
    -------
    ClosedLoopResult
        The optimal trajectory: the solved inputs as applied
        (:func:`~pgmpc_ros.core.pgmpc.applied_input`, in ``U`` to float precision) and
        the states rolled out from them through ``ocp.f`` (``solve_s`` empty: nothing is
        solved per step).

    """
    w = np.asarray(w, dtype=float).reshape(-1, ocp.n_w)[:steps]
    if w.shape[0] < steps:
        raise ValueError(f'need {steps} rows of step data, got {w.shape[0]}')
    start, cpu_start = time.perf_counter(), time.process_time()
    full = ocp.with_horizon(steps)
    if full.gamma != 1.0:
        full = replace(full, gamma=1.0)
    plan = solver_factory(full).solve(np.asarray(x0, float), w)
    if not plan.ok:
        raise RuntimeError(f'full-horizon optimum not solved: {plan.status}')
    inputs = np.array([applied_input(ocp, u, w_k) for u, w_k in zip(plan.u, w)])
    states = np.empty((steps + 1, ocp.n_x))
    states[0] = x0
    for k in range(steps):
        states[k + 1] = ocp.f(states[k], inputs[k], w[k])
    costs = np.array([float(ocp.l(states[k], inputs[k], w[k])) for k in range(steps)])
    return ClosedLoopResult(
        name='optimum', states=states, inputs=inputs, stage_costs=costs,
        total_cost=float(costs.sum()),
        max_violation=trajectory_violation(ocp, states, inputs, w),
        solve_s=np.array([]), levels=np.zeros(steps, dtype=int), centres=None,
        wall_s=time.perf_counter() - start, cpu_s=time.process_time() - cpu_start)
