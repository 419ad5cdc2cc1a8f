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
Guide policies whose price threshold follows the market.

The paper's :class:`~pgmpc_ros.energy.model.RulePolicy` charges the large battery below a
fixed threshold ``p_bar`` and discharges it above. On a real market the price level moves by
a factor of several within a year, and a threshold that suits one month leaves the battery
idle (or always cycling) in another. :class:`TrailingQuantilePolicy` is the same rule with

.. math::

    \bar p(k) = Q_q\{p(j) : k - W < j \le k\},

the ``q``-quantile of the last ``W`` realised prices: causal (a site knows the price of the
current step in every forecast mode), cheap (one quantile of ``W`` numbers per control step,
none per rollout step) and, for every value of the threshold, the constraint-satisfying rule
of Assumption 2. Within one step (the rollout ``phi_pi``, the update of ``x_f`` and the
candidate ``zeta``) the threshold is fixed, so the candidate still ends at the next centre
and recursive feasibility holds as in the paper. The controller is told each step's price
by :class:`ObservingController`, which wraps any controller of the closed loop.
"""

from collections import deque
from dataclasses import dataclass, replace
import math
from typing import Iterable, Mapping, Optional

import numpy as np

from pgmpc_ros.core.pgmpc import Decision
from pgmpc_ros.core.policy import load_policy
from pgmpc_ros.energy.model import EnergyParams, RulePolicy

P_BAR_MODES = ('fixed', 'trailing_quantile')
#: ``policy_class`` of the paper's rule policy, whose threshold ``p_bar_mode`` chooses.
RULE_POLICY_CLASS = 'pgmpc_ros.energy.model:RulePolicy'
#: Default trailing window: 7 days of 30-minute steps.
DEFAULT_WINDOW = 336
#: Default quantile of the trailing window (the large battery charges at 50 and delivers
#: 40 per step, so it stays in balance when it charges a little less than half the time).
DEFAULT_QUANTILE = 0.4


def trailing_quantile(prices: np.ndarray, quantile: float) -> float:
    r"""
    Return the threshold ``Q_q`` of the prices of the trailing window.

    .. math::

        \bar p = Q_q\{p(j) : k - W < j \le k\}

    Parameters
    ----------
    prices : numpy.ndarray
        The window's prices (at least one).
    quantile : float
        ``q`` in ``[0, 1]`` (linear interpolation between order statistics).

    Returns
    -------
    float
        The threshold.

    """
    return float(np.quantile(np.asarray(prices, dtype=float), quantile))


class TrailingQuantilePolicy:
    """
    The rule policy with the threshold ``p_bar(k)`` of the last ``window`` prices seen.

    Parameters
    ----------
    params : EnergyParams
        Model numbers; ``params.p_bar`` is the threshold until a price has been seen.
    window : int
        ``W``, the number of past steps whose prices set the threshold.
    quantile : float
        ``q`` in ``[0, 1]``.
    history : iterable of float, optional
        Prices before the first step (a site's record), oldest first; the last ``window``
        are kept.

    """

    def __init__(self, params: EnergyParams = EnergyParams(), window: int = DEFAULT_WINDOW,
                 quantile: float = DEFAULT_QUANTILE, history: Optional[Iterable[float]] = None):
        check_policy_parameters('trailing_quantile', window, quantile)
        self.params = params
        self.window = int(window)
        self.quantile = float(quantile)
        self._seed = tuple(float(p) for p in (() if history is None else history))[-self.window:]
        self.reset()

    @property
    def p_bar(self) -> float:
        """Return the threshold in force at the current step."""
        return self._rule.params.p_bar

    @property
    def rule(self) -> RulePolicy:
        """Return the rule policy in force at the current step (its threshold ``p_bar(k)``)."""
        return self._rule

    def reset(self) -> None:
        """Return to the prices of ``history``: the state of the first step."""
        self._prices = deque(self._seed, maxlen=self.window)
        self._set_threshold()

    def observe(self, price: float) -> None:
        """Add the realised price ``p(k)`` of the current step and update ``p_bar(k)``."""
        price = float(price)
        if not np.isfinite(price):
            raise ValueError(f'price must be finite, got {price}')
        self._prices.append(price)
        self._set_threshold()

    def __call__(self, x: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Return ``pi(x)`` of the rule with the threshold ``p_bar(k)``."""
        return self._rule(x, w)

    def _set_threshold(self) -> None:
        p_bar = (trailing_quantile(np.fromiter(self._prices, float), self.quantile)
                 if self._prices else self.params.p_bar)
        self._rule = RulePolicy(replace(self.params, p_bar=p_bar))


@dataclass(frozen=True)
class GuideSettings:
    """
    The guide policy of a site: ``p_bar_mode``, ``p_bar_window`` and ``p_bar_quantile``.

    ``fixed`` is the paper's rule with ``EnergyParams.p_bar``; ``trailing_quantile`` the
    rule with the threshold ``p_bar(k)`` of :class:`TrailingQuantilePolicy`.
    """

    mode: str = 'fixed'
    window: int = DEFAULT_WINDOW
    quantile: float = DEFAULT_QUANTILE

    def __post_init__(self):
        check_policy_parameters(self.mode, self.window, self.quantile)


def guide_settings(parameters: Mapping[str, object]) -> GuideSettings:
    """
    Return the guide settings of a node's parameters (``p_bar_mode``, ...; defaults else).

    Raises
    ------
    ValueError
        A value of the wrong type or out of range (one line).

    """
    mode = parameters.get('p_bar_mode', 'fixed')
    window = parameters.get('p_bar_window', DEFAULT_WINDOW)
    quantile = parameters.get('p_bar_quantile', DEFAULT_QUANTILE)
    if not isinstance(mode, str):
        raise ValueError(f'p_bar_mode must be a string, got {mode!r}')
    if isinstance(window, bool) or not isinstance(window, int):
        raise ValueError(f'p_bar_window must be an integer (steps), got {window!r}')
    if isinstance(quantile, bool) or not isinstance(quantile, float):
        raise ValueError(f'p_bar_quantile must be a double (0.4, not 0), got {quantile!r}')
    return GuideSettings(mode, window, quantile)


def check_policy_parameters(mode: str, window: int, quantile: float) -> None:
    """Raise ``ValueError`` (one line) unless the guide policy parameters are usable."""
    if mode not in P_BAR_MODES:
        raise ValueError(f'p_bar_mode must be one of {", ".join(P_BAR_MODES)}, got {mode!r}')
    if isinstance(window, bool) or int(window) != window or window < 1:
        raise ValueError(f'p_bar_window must be an integer >= 1 (steps), got {window!r}')
    if not (math.isfinite(float(quantile)) and 0.0 <= float(quantile) <= 1.0):
        raise ValueError(f'p_bar_quantile must lie in [0, 1], got {quantile!r}')


def guide_policy(policy_class: str, params: EnergyParams, guide: GuideSettings):
    """
    Build the nodes' guide policy: ``policy_class`` for ``fixed``, else the trailing rule.

    Raises
    ------
    ValueError
        ``trailing_quantile`` with a ``policy_class`` other than the rule policy (the
        threshold is the rule's), or a class that cannot be loaded.

    """
    if guide.mode == 'fixed':
        return load_policy(policy_class, params=params)
    if policy_class != RULE_POLICY_CLASS:
        raise ValueError(f'p_bar_mode {guide.mode} sets the threshold of the rule policy '
                         f'({RULE_POLICY_CLASS}), not of {policy_class}')
    return make_policy(params, guide.mode, guide.window, guide.quantile)


def make_policy(params: EnergyParams, mode: str = 'fixed', window: int = DEFAULT_WINDOW,
                quantile: float = DEFAULT_QUANTILE, history: Optional[Iterable[float]] = None):
    """
    Build the guide policy of ``p_bar_mode``.

    Parameters
    ----------
    params : EnergyParams
        Model numbers (``p_bar`` is the fixed threshold).
    mode : str
        ``fixed`` (the paper's rule) or ``trailing_quantile``.
    window, quantile : int, float
        ``p_bar_window`` and ``p_bar_quantile`` (``trailing_quantile`` only).
    history : iterable of float, optional
        Prices before the first step (``trailing_quantile`` only).

    Returns
    -------
    RulePolicy or TrailingQuantilePolicy
        The policy.

    """
    check_policy_parameters(mode, window, quantile)
    if mode == 'fixed':
        return RulePolicy(params)
    return TrailingQuantilePolicy(params, window, quantile, history)


def observe_price(policy, w: np.ndarray) -> None:
    """
    Tell a policy that keeps a price record the realised price ``p(k) = w[0, 0]`` of the step.

    The controllers' data window starts with the current step, whose price is known in
    every forecast mode. A policy without ``observe`` (the fixed rule) is left alone.
    """
    if hasattr(policy, 'observe'):
        policy.observe(float(np.atleast_2d(np.asarray(w, dtype=float))[0, 0]))


class ObservingController:
    """
    A closed-loop controller that first tells its guide policy the price of the step.

    ``step(x, w)`` calls :func:`observe_price`, then the wrapped controller. ``reset``
    resets the controller only: the price record belongs to the market, not to a run of
    the controller (a controller started afresh mid-run keeps the threshold it had).

    Parameters
    ----------
    controller : object
        Has ``name``, ``reset()`` and ``step(x, w) -> Decision``.
    policy : callable
        The guide policy the controller uses.

    """

    def __init__(self, controller, policy):
        self.controller = controller
        self.policy = policy
        self.name = controller.name

    def reset(self) -> None:
        """Reset the controller (not the policy's price record)."""
        self.controller.reset()

    def step(self, x: np.ndarray, w: np.ndarray) -> Decision:
        """Observe ``p(k) = w[0, 0]``, then decide."""
        observe_price(self.policy, w)
        return self.controller.step(x, w)
