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
The paper's energy example: two batteries and a grid under a time-varying price.

State ``x = (x1, x2)`` (small and large battery energy; the step index ``k`` is the
augmenting time component), input ``u = (u1, ..., u5)``:

* ``x1+ = x1 + eta1 u2 - u4 / eta1`` and ``x2+ = x2 + eta2 u3 - u5 / eta2``;
* ``l(x, u) = p(k) (u1 + u2 + u3)``;
* ``u1 + u4 + u5 = E_ref``, ``0 <= x1 <= 2400``, ``0 <= x2 <= 33600``, ``0 <= u_i <= 100``.

The per-step data ``w(k)`` is the price ``p(k)`` (``n_w = 1``) and the demand balance is
``u1 + u4 + u5 = E_ref``. With a time-varying demand ``e(k)`` (energy per step, a price
file's ``demand`` column) the step data are ``w(k) = (p(k), e(k))`` (``n_w = 2``) and the
balance is ``u1 + u4 + u5 = e(k)``: ``e = 0`` and ``D = (0, 1)`` in the core's
``E u = e + D w(k)``, the cost map ``G`` with a zero row for the demand
(:func:`energy_ocp` with ``demand=True``; :func:`step_demand`).

Prices may be negative (real day-ahead markets have hundreds of such hours a year). The
stage cost is then no longer non-negative, as the paper assumes, but it is bounded below on
the bounded input set: with ``p_min`` the lowest price and ``u1, u2, u3`` the grid imports,
``l(x, u) >= -c`` with ``c = max(0, -p_min) (u1_max + u2_max + u3_max)``
(:func:`cost_shift`). Adding the constant ``c`` to every stage gives a non-negative stage
cost ``l + c`` that changes no decision: over any horizon of ``N`` steps every candidate
input sequence gains the same ``c sum_k gamma^k``, so the minimisers, the policy's rollouts
and the terminal ingredients are those of ``l``. The paper's results hold for the shifted
cost, and its theory checks take ``c`` where they need ``l >= 0``; reported costs are the
unshifted ones (what the site pays).
"""

from dataclasses import dataclass
import math

import numpy as np

from pgmpc_ros.core.problem import EconomicOCP, LinearStructure


def stack(*components):
    """
    Stack scalar expressions into a state vector, numeric or symbolic.

    Model functions written with plain arithmetic and this helper work on numpy arrays
    (returning a float array) and on CasADi symbols (returning a column ``vertcat``).
    """
    if all(isinstance(c, (int, float, np.number)) for c in components):
        return np.array(components, dtype=float)
    import casadi
    return casadi.vertcat(*components)


@dataclass(frozen=True)
class EnergyParams:
    """
    Numbers of the energy example (paper, section IV).

    Attributes
    ----------
    eta1, eta2 : float
        Efficiencies of the small and the large battery.
    e_ref : float
        Demand per step, met by ``u1 + u4 + u5``.
    x1_max, x2_max : float
        Capacities of the small and the large battery.
    u_max : float
        Upper bound of every input.
    p_bar : float
        Price threshold of the rule-based policy.
    u3_bar : float
        Charging rate of the rule-based policy.
    dt : float
        Sampling time in hours (only for time stamps and labels).

    """

    eta1: float = 0.99
    eta2: float = 0.95
    e_ref: float = 40.0
    x1_max: float = 2400.0
    x2_max: float = 33600.0
    u_max: float = 100.0
    p_bar: float = 2.0
    u3_bar: float = 50.0
    dt: float = 0.5

    def __post_init__(self):
        for name in ('eta1', 'eta2'):
            value = getattr(self, name)
            if not (0.0 < value <= 1.0):
                raise ValueError(f'{name} must lie in (0, 1], got {value}')
        for name in ('e_ref', 'x1_max', 'x2_max', 'u_max', 'u3_bar', 'dt'):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) > 0.0):
                raise ValueError(f'{name} must be finite and > 0, got {getattr(self, name)}')
        if self.e_ref > self.u_max:
            raise ValueError('e_ref must not exceed u_max: the grid alone must meet demand')

    @property
    def x_max(self) -> np.ndarray:
        """Return the battery capacities ``(x1_max, x2_max)``."""
        return np.array([self.x1_max, self.x2_max])


N_X, N_U, N_W = 2, 5, 1
STATE_NAMES = ('x1', 'x2')
INPUT_NAMES = ('u1', 'u2', 'u3', 'u4', 'u5')
#: Inputs that import from the grid (``u1, u2, u3``): the stage cost is the price times
#: their sum.
IMPORTS = 3


def energy_linear_structure(params: EnergyParams, demand: bool = False) -> LinearStructure:
    """
    Return ``A``, ``B`` and ``G`` of the energy example (``l = p (u1 + u2 + u3)``).

    With ``demand`` the step data are ``(p(k), e(k))`` and ``G`` has a zero second row: the
    demand costs nothing by itself.
    """
    A = np.eye(N_X)
    B = np.array([
        [0.0, params.eta1, 0.0, -1.0 / params.eta1, 0.0],
        [0.0, 0.0, params.eta2, 0.0, -1.0 / params.eta2],
    ])
    G = np.array([[1.0, 1.0, 1.0, 0.0, 0.0]])
    if demand:
        G = np.vstack([G, np.zeros((1, N_U))])
    return LinearStructure(A=A, B=B, G=G)


def energy_ocp(params: EnergyParams = EnergyParams(), N: int = 48,
               gamma: float = 1.0, demand: bool = False) -> EconomicOCP:
    """
    Build the energy example as an :class:`EconomicOCP`.

    Parameters
    ----------
    params : EnergyParams
        Model numbers.
    N : int
        Prediction horizon.
    gamma : float
        Discount factor.
    demand : bool
        The step data carry the demand: ``w(k) = (p(k), e(k))`` and the balance is
        ``u1 + u4 + u5 = e(k)``; else ``w(k) = (p(k),)`` and ``u1 + u4 + u5 = E_ref``.

    Returns
    -------
    EconomicOCP
        The problem, with its linear structure set.

    """
    structure = energy_linear_structure(params, demand)
    eta1, eta2 = params.eta1, params.eta2

    def f(x, u, w):
        return stack(x[0] + eta1 * u[1] - u[3] / eta1,
                     x[1] + eta2 * u[2] - u[4] / eta2)

    def l(x, u, w):  # noqa: E743 (the paper names the stage cost l)
        return w[0] * (u[0] + u[1] + u[2])

    balance = {'n_w': N_W + 1, 'e': np.zeros(1), 'D': np.array([[0.0, 1.0]])} if demand else {
        'n_w': N_W, 'e': np.array([params.e_ref])}
    return EconomicOCP(
        n_x=N_X, n_u=N_U, f=f, l=l,
        x_lb=np.zeros(N_X), x_ub=params.x_max,
        u_lb=np.zeros(N_U), u_ub=np.full(N_U, params.u_max),
        E=np.array([[1.0, 0.0, 0.0, 1.0, 1.0]]),
        gamma=gamma, N=N, terminal_idx=(0, 1), linear=structure,
        state_names=STATE_NAMES, input_names=INPUT_NAMES, **balance)


def step_demand(params: EnergyParams, w_k) -> float:
    """
    Return the demand ``e(k)`` of the step with data ``w_k``.

    ``w_k = (p(k), e(k))`` carries it; ``w_k = (p(k),)`` does not, and ``E_ref`` holds.
    """
    return float(w_k[1]) if len(w_k) > N_W else params.e_ref


@dataclass(frozen=True)
class RulePolicy:
    """
    The paper's rule-based guiding policy, made constraint-satisfying (Assumption 2).

    ``pi(x) = (E_ref, 0, min(u3_bar, (x2_max - x2) / eta2), 0, 0)`` if ``p(k) < p_bar``,
    else ``u5 = min(E_ref, eta2 x2)`` and ``pi(x) = (E_ref - u5, 0, 0, 0, u5)``. The two
    ``min`` terms keep ``0 <= x2+ <= x2_max``; the printed policy can leave that range.

    Attributes
    ----------
    params : EnergyParams
        Model numbers, including ``p_bar`` and ``u3_bar``.

    """

    params: EnergyParams = EnergyParams()

    def __call__(self, x: np.ndarray, w: np.ndarray) -> np.ndarray:
        """
        Return ``pi(x)`` for the battery state ``x`` and the step data ``w``.

        ``w = (p(k),)``, or ``(p(k), e(k))`` with the step's demand in place of ``E_ref``
        (:func:`step_demand`).
        """
        p = self.params
        x2 = float(x[1])
        demand = step_demand(p, w)
        if float(w[0]) < p.p_bar:
            u3 = min(p.u3_bar, max(0.0, (p.x2_max - x2) / p.eta2))
            return np.array([demand, 0.0, u3, 0.0, 0.0])
        u5 = min(demand, max(0.0, p.eta2 * x2))
        return np.array([demand - u5, 0.0, 0.0, 0.0, u5])


def cost_shift(params: EnergyParams, p_min: float) -> float:
    r"""
    Return the constant that makes the stage cost non-negative for prices ``>= p_min``.

    .. math::

        c = \max(0, -p_{\min}) \sum_{i \in \{1, 2, 3\}} \bar u_i,
        \qquad l(x, u) + c \ge 0 \quad \text{for } 0 \le u \le \bar u,

    since ``l = p (u1 + u2 + u3)`` with ``0 <= u_i <= u_max``. Adding ``c`` to every stage
    changes no decision (see the module docstring).

    Parameters
    ----------
    params : EnergyParams
        Model numbers (``u_max`` bounds every input).
    p_min : float
        The lowest price the cost may see.

    Returns
    -------
    float
        ``c >= 0``; 0 when no price is negative.

    """
    if not math.isfinite(p_min):
        raise ValueError(f'p_min must be finite, got {p_min}')
    return max(0.0, -float(p_min)) * IMPORTS * params.u_max


def grid_only_input(params: EnergyParams, w_k=(0.0,)) -> np.ndarray:
    """
    Return the safe command that meets demand from the grid alone: ``(e(k), 0, 0, 0, 0)``.

    ``e(k)`` is the step's demand (:func:`step_demand`): ``E_ref`` for step data without
    one, so a caller with step data ``(p(k),)`` may leave ``w_k`` out.
    """
    return np.array([step_demand(params, w_k), 0.0, 0.0, 0.0, 0.0])
