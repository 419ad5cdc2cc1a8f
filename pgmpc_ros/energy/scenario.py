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
Scenarios: the price profile, the initial state and the controller settings of a run.

A :class:`Scenario` is everything a closed-loop comparison needs. Bad input raises
:class:`ScenarioError` with a one-line message fit for a user.
"""

from dataclasses import dataclass, field, replace
from datetime import datetime
import math
from typing import Optional

import numpy as np

from pgmpc_ros.core.problem import EconomicOCP, RHO_MAX, TerminalIngredients
from pgmpc_ros.energy.errors import ScenarioError
from pgmpc_ros.energy.forecast import DEFAULT_TZ, forecast_mode, Forecaster, time_zone
from pgmpc_ros.energy.model import energy_ocp, EnergyParams
from pgmpc_ros.energy.policies import GuideSettings
from pgmpc_ros.energy.price_profile import default_prices, DEFAULT_X0
from pgmpc_ros.energy.prices import EPOCH, PriceSeries

#: Paper values (section IV).
PAPER_STEPS = 1152
PAPER_HORIZON = 48
PAPER_TAU = 1680.0
PAPER_RHO = 1.5
PAPER_GAMMA = 1.0


@dataclass(frozen=True)
class Scenario:
    """
    One run of the energy example.

    Attributes
    ----------
    prices : numpy.ndarray
        ``p(k)``, at least ``steps + N`` entries.
    x0 : numpy.ndarray
        Initial battery energies ``(x1, x2)``.
    steps : int
        Closed-loop steps.
    N : int
        Prediction horizon.
    gamma : float
        Discount factor.
    terminal : TerminalIngredients
        ``tau`` and ``rho`` of PG-MPC.
    params : EnergyParams
        Model numbers (``params.dt``: the step length).
    start : datetime.datetime
        The real instant of step 0 (aware; the UNIX epoch for a profile without timestamps).
    forecast : str
        What the controllers plan on: ``perfect`` (the realised prices) or ``day_ahead``
        (see :mod:`pgmpc_ros.energy.forecast`). The plant always pays the realised price.
    tz : str
        The market's IANA time zone (the day-ahead rule runs on its local days).
    guide : GuideSettings
        The guide policy (``p_bar_mode``, ``p_bar_window``, ``p_bar_quantile``; the site's
        ``pgmpc_node`` parameters), which every closed loop of the run is guided by.
    history : numpy.ndarray
        Realised prices before step 0, oldest first (the record a trailing guide policy
        starts from; empty: it starts with ``params.p_bar``, as the nodes do).
    demand : numpy.ndarray or None
        The demand ``e(k)`` of each step (energy per step, as many as ``prices``), or None:
        ``params.e_ref`` holds. With a demand the step data are ``(p(k), e(k))`` and the
        balance is ``u1 + u4 + u5 = e(k)``.

    """

    prices: np.ndarray
    x0: np.ndarray
    steps: int = PAPER_STEPS
    N: int = PAPER_HORIZON
    gamma: float = PAPER_GAMMA
    terminal: TerminalIngredients = field(
        default_factory=lambda: TerminalIngredients(PAPER_TAU, PAPER_RHO))
    params: EnergyParams = EnergyParams()
    start: datetime = EPOCH
    forecast: str = 'perfect'
    tz: str = DEFAULT_TZ
    guide: GuideSettings = GuideSettings()
    history: np.ndarray = field(default_factory=lambda: np.zeros(0))
    demand: Optional[np.ndarray] = None

    def __post_init__(self):
        try:
            prices = np.array(self.prices, dtype=float)
            x0 = np.array(self.x0, dtype=float).reshape(-1)
            history = np.array(self.history, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ScenarioError('prices and x0 must be numbers') from None
        if prices.ndim > 1 and prices.size != prices.shape[0]:
            # a (T, 2) table flattened row by row would interleave its columns
            raise ScenarioError(f'prices must be one price per step (shape (T,) or (T, 1)), '
                                f'got shape {prices.shape}')
        prices = prices.reshape(-1)
        prices.setflags(write=False)
        x0.setflags(write=False)
        history.setflags(write=False)
        object.__setattr__(self, 'prices', prices)
        object.__setattr__(self, 'history', history)
        object.__setattr__(self, 'x0', x0)
        if self.demand is not None:
            try:
                demand = np.array(self.demand, dtype=float).reshape(-1)
            except (TypeError, ValueError):
                raise ScenarioError('demand must be numbers') from None
            demand.setflags(write=False)
            object.__setattr__(self, 'demand', demand)
        object.__setattr__(self, 'forecast', forecast_mode(self.forecast))
        time_zone(self.tz)
        if not isinstance(self.start, datetime) or self.start.utcoffset() is None:
            raise ScenarioError(f'start must be a timezone-aware instant, got {self.start!r}')
        validate(self)

    @property
    def ocp(self) -> EconomicOCP:
        """Return the energy problem with this scenario's horizon and discount."""
        return energy_ocp(self.params, self.N, self.gamma, demand=self.demand is not None)

    @property
    def w(self) -> np.ndarray:
        """Return the step data of the run: rows ``(p(k),)`` or ``(p(k), e(k))``, ``steps + N``."""
        return self.series.w[:self.steps + self.N]

    @property
    def series(self) -> PriceSeries:
        """Return the prices (and demands) as a :class:`~pgmpc_ros.energy.prices.PriceSeries`."""
        return PriceSeries(self.start, self.params.dt * 3600.0, self.prices, self.demand)

    def forecaster(self) -> Forecaster:
        """Return the :class:`~pgmpc_ros.energy.forecast.Forecaster` the controllers plan on."""
        return Forecaster(self.series, self.N, self.forecast, self.tz)

    def replace(self, **changes) -> 'Scenario':
        """Return a copy with some fields changed (validated again)."""
        return replace(self, **changes)


def validate(s: Scenario) -> None:
    """Raise :class:`ScenarioError` when the scenario cannot be run."""
    if not isinstance(s.N, (int, np.integer)) or s.N < 1:
        raise ScenarioError(f'horizon N must be an integer >= 1, got {s.N}')
    if not isinstance(s.steps, (int, np.integer)) or s.steps < 1:
        raise ScenarioError(f'steps must be an integer >= 1, got {s.steps}')
    if (isinstance(s.gamma, bool) or not isinstance(s.gamma, (int, float, np.number))
            or not (0.0 < s.gamma <= 1.0)):
        raise ScenarioError(f'gamma must lie in (0, 1], got {s.gamma!r}')
    if not isinstance(s.terminal, TerminalIngredients):
        raise ScenarioError(f'terminal must be TerminalIngredients(tau, rho), got '
                            f'{s.terminal!r}')
    if not isinstance(s.params, EnergyParams):
        raise ScenarioError(f'params must be EnergyParams, got {s.params!r}')
    if s.x0.shape != (2,) or not np.all(np.isfinite(s.x0)):
        raise ScenarioError(f'x0 must be two finite numbers X1,X2, got {list(s.x0)}')
    x_max = s.params.x_max
    if np.any(s.x0 < 0.0) or np.any(s.x0 > x_max):
        raise ScenarioError(
            f'x0 = ({float(s.x0[0])!r}, {float(s.x0[1])!r}) is outside the battery bounds '
            f'0 <= x1 <= {x_max[0]:g}, 0 <= x2 <= {x_max[1]:g}')
    if not np.all(np.isfinite(s.prices)) or not np.all(np.isfinite(s.history)):
        raise ScenarioError('prices must be finite')
    if not isinstance(s.guide, GuideSettings):
        raise ScenarioError(f'guide must be GuideSettings, got {s.guide!r}')
    if s.demand is not None:
        validate_demand(s.demand, s.prices, s.params)
    needed = s.steps + s.N
    if s.prices.size < needed:
        raise ScenarioError(
            f'price profile has {s.prices.size} rows but steps + N = {s.steps} + {s.N} '
            f'= {needed} are needed')


def validate_demand(demand: np.ndarray, prices: np.ndarray, params: EnergyParams) -> None:
    """Raise :class:`ScenarioError` unless each ``e(k)`` lies in ``[0, u_max]``, one per price."""
    if demand.shape != prices.shape:
        raise ScenarioError(f'demand has {demand.size} steps, prices {prices.size}')
    if not np.all(np.isfinite(demand)):
        raise ScenarioError('demand must be finite')
    bad = np.flatnonzero((demand < 0.0) | (demand > params.u_max))
    if bad.size:
        k = int(bad[0])
        raise ScenarioError(f'demand {float(demand[k])!r} of step {k} is outside '
                            f'[0, u_max = {params.u_max:g}]: the grid alone must meet it')


def make_terminal(tau: float, rho: float) -> TerminalIngredients:
    """Build :class:`TerminalIngredients`, turning a bad value into a :class:`ScenarioError`."""
    if not math.isfinite(tau) or tau < 0.0:
        raise ScenarioError(f'tau must be >= 0, got {tau}')
    if not math.isfinite(rho) or rho <= 0.0:
        raise ScenarioError(f'rho must be > 0, got {rho}')
    if rho > RHO_MAX:
        raise ScenarioError(f'rho must be <= {RHO_MAX:g} (larger weights break the solver '
                            f'numerics and gain nothing), got {rho:g}')
    return TerminalIngredients(tau, rho)


def default_scenario(steps: Optional[int] = None) -> Scenario:
    """Return the embedded default 24-day scenario (see :mod:`pgmpc_ros.energy.price_profile`)."""
    return Scenario(prices=default_prices(), x0=np.array(DEFAULT_X0),
                    steps=PAPER_STEPS if steps is None else steps)
