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
A nonlinear variant of the energy example: the large battery charges less well when full.

Same state, inputs, cost and constraints as :mod:`pgmpc_ros.energy.model`, except that the
charging efficiency of the large battery depends on its state of charge:

* ``eta2c(x2) = eta2_max - c x2 / x2_max``, with ``eta2_max = 0.99`` and ``c = 0.08``
  (0.99 when empty, 0.91 when full, 0.95 (the paper's ``eta2``) at half charge);
* ``x1+ = x1 + eta1 u2 - u4 / eta1`` (unchanged);
* ``x2+ = x2 + eta2c(x2) u3 - u5 / eta2`` (discharging keeps the paper's ``eta2 = 0.95``).

The product ``x2 u3`` makes ``f`` bilinear, so the problem has no
:class:`~pgmpc_ros.core.problem.LinearStructure` (``linear=None``): only the CasADi
backend solves it; the cvxpy backend refuses it with a ``ValueError``.
"""

from dataclasses import dataclass, replace

import numpy as np

from pgmpc_ros.core.problem import EconomicOCP
from pgmpc_ros.energy.model import energy_ocp, EnergyParams, stack


@dataclass(frozen=True)
class SocBatteryParams:
    """
    Numbers of the state-of-charge dependent example.

    Attributes
    ----------
    energy : EnergyParams
        The energy example's numbers (``eta2`` is the discharging efficiency here).
    eta2_max : float
        Charging efficiency of the empty large battery.
    c : float
        Drop of the charging efficiency from empty to full: ``eta2c(x2_max) = eta2_max - c``.

    """

    energy: EnergyParams = EnergyParams()
    eta2_max: float = 0.99
    c: float = 0.08

    def __post_init__(self):
        if not (0.0 < self.eta2_max <= 1.0):
            raise ValueError(f'eta2_max must lie in (0, 1], got {self.eta2_max}')
        if not (0.0 <= self.c < self.eta2_max):
            raise ValueError(f'c must lie in [0, eta2_max), got {self.c}')


def eta2c(params: SocBatteryParams, x2):
    """
    Return the large battery's charging efficiency at energy ``x2``.

    ``eta2c(x2) := eta2_max - c x2 / x2_max``; works on numbers and on CasADi symbols.
    """
    return params.eta2_max - params.c * x2 / params.energy.x2_max


def soc_battery_ocp(params: SocBatteryParams = SocBatteryParams(), N: int = 48,
                    gamma: float = 1.0) -> EconomicOCP:
    """
    Build the state-of-charge dependent energy example as an :class:`EconomicOCP`.

    Parameters
    ----------
    params : SocBatteryParams
        Model numbers.
    N : int
        Prediction horizon.
    gamma : float
        Discount factor.

    Returns
    -------
    EconomicOCP
        The problem, with ``linear=None``.

    """
    p = params.energy
    eta1, eta2 = p.eta1, p.eta2

    def f(x, u, w):
        return stack(x[0] + eta1 * u[1] - u[3] / eta1,
                     x[1] + eta2c(params, x[1]) * u[2] - u[4] / eta2)

    # Everything else (cost, constraints, names) is the energy example's.
    return replace(energy_ocp(p, N, gamma), f=f, linear=None)


@dataclass(frozen=True)
class SocRulePolicy:
    """
    The rule policy of the energy example with the state-dependent charging efficiency.

    ``pi(x) = (E_ref, 0, min(u3_bar, (x2_max - x2) / eta2c(x2)), 0, 0)`` if ``p(k) < p_bar``,
    else ``u5 = min(E_ref, eta2 x2)`` and ``pi(x) = (E_ref - u5, 0, 0, 0, u5)``. The two
    ``min`` terms keep ``0 <= x2+ <= x2_max`` exactly (Assumption 2), since ``eta2c`` is
    evaluated at the current ``x2``.

    Attributes
    ----------
    params : SocBatteryParams
        Model numbers, including ``p_bar`` and ``u3_bar`` of the energy example.

    """

    params: SocBatteryParams = SocBatteryParams()

    def __call__(self, x: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Return ``pi(x)`` for the battery state ``x`` and the step data ``w = (p(k),)``."""
        p = self.params.energy
        x2 = float(x[1])
        if float(w[0]) < p.p_bar:
            room = max(0.0, (p.x2_max - x2) / eta2c(self.params, x2))
            return np.array([p.e_ref, 0.0, min(p.u3_bar, room), 0.0, 0.0])
        u5 = min(p.e_ref, max(0.0, p.eta2 * x2))
        return np.array([p.e_ref - u5, 0.0, 0.0, 0.0, u5])
