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

"""An analytic bound on the Lipschitz constant ``L`` of ``J_pi`` for the rule policy."""

from typing import Optional, Sequence

import numpy as np


def rule_policy_lipschitz_bound(params, prices: Sequence[float], gamma: float = 1.0,
                                k_max: Optional[int] = None,
                                thresholds: Optional[Sequence[float]] = None) -> float:
    r"""
    Return an upper bound on ``L`` of ``J_pi`` for the energy example's rule policy.

    ``L <= max_{k <= k_max} B(k)`` with ``B(k) = max_{j >= 0} gamma^j c(p(k + j))``,
    ``c(p) = |p| / eta2`` if ``p < p_bar`` else ``c(p) = eta2 |p|``.
    Proof: ``J_pi`` depends on ``x2`` only; the policy's maps ``x2 -> min(x2 + eta2 u3_bar,
    x2_max)`` and ``x2 -> max(x2 - E_ref / eta2, 0)`` are monotone and 1-Lipschitz, so for
    two rollouts from step ``k`` the gap ``delta_j = x2a(j) - x2b(j) >= 0`` never increases.
    A charging step changes the cost gap by ``-p (delta_j - delta_{j+1}) / eta2``, a
    discharging one by ``-p eta2 (delta_j - delta_{j+1})``; with the weights ``gamma^j``
    the total is at most ``B(k) sum_j (delta_j - delta_{j+1}) <= B(k) |xa - xb|`` in
    absolute value, whatever the signs of the prices (hence ``|p|``: a negative price makes a
    charging step's cost gap positive). It holds for every truncation of the sum too.

    The proof takes the threshold as fixed over the rollout only, so it holds for each step
    ``k`` of a guide whose threshold ``p_bar(k)`` is fixed within a control step and moves
    between steps (:class:`~pgmpc_ros.energy.policies.TrailingQuantilePolicy`): with
    ``thresholds``, ``B(k)`` uses the threshold in force at ``k``,

    .. math::

        B(k) = \max_{j \ge 0} \gamma^j c_{\bar p(k)}(p(k + j)), \qquad
        c_{\bar p}(p) = \begin{cases} |p| / \eta_2 & p < \bar p \\
                                        \eta_2 |p| & p \ge \bar p. \end{cases}

    Parameters
    ----------
    params : EnergyParams
        Gives ``eta2`` and ``p_bar``.
    prices : sequence of float
        The prices ``p(0), p(1), ...`` the rollouts can see (up to the truncation).
    gamma : float
        Discount factor.
    k_max : int, optional
        Largest step of a state the bound must cover; default: every step.
    thresholds : sequence of float, optional
        ``p_bar(k)`` in force at each step ``k = 0..k_max``; default ``params.p_bar`` at
        every step.

    Returns
    -------
    float
        The bound.

    Raises
    ------
    ValueError
        ``thresholds`` shorter than the steps ``0..k_max`` the bound covers.

    """
    p = np.asarray(prices, dtype=float).reshape(-1)
    if not p.size:
        return 0.0
    k_max = p.size - 1 if k_max is None else min(int(k_max), p.size - 1)
    if thresholds is None:
        thresholds = np.full(k_max + 1, params.p_bar)
    return float(np.max(_per_step_bounds(params, p, gamma, k_max, thresholds)))


def _price_weights(params, prices: np.ndarray, p_bar: float) -> np.ndarray:
    """Return ``c(p)`` of :func:`rule_policy_lipschitz_bound` for the threshold ``p_bar``."""
    return np.abs(np.where(prices < p_bar, prices / params.eta2, params.eta2 * prices))


def _per_step_bounds(params, prices: np.ndarray, gamma: float, k_max: int,
                     thresholds: Sequence[float]) -> np.ndarray:
    """Return ``B(k)``, ``k = 0..k_max``, each with its own threshold ``p_bar(k)``."""
    p_bar = np.asarray(thresholds, dtype=float).reshape(-1)
    if p_bar.size < k_max + 1:
        raise ValueError(f'thresholds has {p_bar.size} steps, the bound covers {k_max + 1}')
    discount = gamma ** np.arange(prices.size)
    n = prices.size
    return np.array([np.max(discount[:n - k] * _price_weights(params, prices[k:], p_bar[k]))
                     for k in range(k_max + 1)])
