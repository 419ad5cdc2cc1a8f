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
Price forecasts: what a controller may know of the step data at each step.

``perfect``: the realised step data of the whole horizon (the paper's setting).

``day_ahead``: the information of a site on a day-ahead market. The auction for day
``D + 1`` closes at noon and its prices are published around 13:00 local time on day ``D``.
At a step of local day ``D`` the step data are known to the end of ``D``, and from 13:00
local time on (the step's start instant) to the end of ``D + 1``. The rest of the horizon
repeats, hour for hour in local wall-clock time, the last known day: a step at 18:30 two days
ahead gets the price of 18:30 on the last known day. A wall time that the last known day
lacks (the hour skipped when clocks go forward) takes the hour after it, as a local clock
reads it; a series that starts after local midnight repeats its first step for the hours of
its first day before its start.

Every column of the step data (the price, and the demand when there is one) is forecast
alike.
"""

from dataclasses import dataclass, field
from datetime import datetime, timedelta, timezone
import math
from typing import Dict, Tuple
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

import numpy as np

from pgmpc_ros.energy.errors import ScenarioError
from pgmpc_ros.energy.prices import PriceSeries

#: Forecast modes, as the nodes' ``forecast`` parameter spells them.
FORECAST_MODES = ('perfect', 'day_ahead')
#: Local time zone of the market (the shipped data are Belgian).
DEFAULT_TZ = 'Europe/Brussels'
#: Local hour from which the next day's day-ahead prices are known.
PUBLICATION_HOUR = 13


def forecast_mode(text: str) -> str:
    """
    Return the forecast mode ``text`` names (``day-ahead`` as on a command line is accepted).

    Raises
    ------
    ScenarioError
        Not a forecast mode.

    """
    mode = str(text).strip().lower().replace('-', '_')
    if mode not in FORECAST_MODES:
        raise ScenarioError(f'forecast must be perfect or day-ahead, got {text!r}')
    return mode


def time_zone(name: str) -> ZoneInfo:
    """
    Return the IANA time zone ``name`` (``Europe/Brussels``).

    Raises
    ------
    ScenarioError
        Unknown zone (or no time-zone database: the ``tzdata`` package provides one).

    """
    try:
        return ZoneInfo(str(name))
    except (ZoneInfoNotFoundError, ValueError):
        raise ScenarioError(f'unknown time zone {name!r} (an IANA name such as '
                            f'{DEFAULT_TZ})') from None


def known_until(instant: datetime, tz: ZoneInfo,
                publication_hour: int = PUBLICATION_HOUR) -> datetime:
    """
    Return the instant up to which day-ahead prices are known at ``instant`` (UTC).

    It is local midnight at the end of day ``D`` (the local day of ``instant``), or at the
    end of ``D + 1`` from ``publication_hour`` local time on.

    Parameters
    ----------
    instant : datetime.datetime
        An aware instant.
    tz : zoneinfo.ZoneInfo
        The market's local time zone.
    publication_hour : int
        Local hour of the day-ahead publication.

    Returns
    -------
    datetime.datetime
        The end of the last known local day, in UTC.

    """
    local = instant.astimezone(tz)
    days = 2 if local.hour >= publication_hour else 1
    midnight = datetime.combine(local.date() + timedelta(days=days), datetime.min.time(),
                                tzinfo=tz)
    return midnight.astimezone(timezone.utc)


@dataclass(frozen=True)
class Forecaster:
    """
    The step-data windows a controller sees: :meth:`window` ``(k)`` for steps ``k..k+N``.

    Build it once per series (it tabulates the local time of every step).

    Attributes
    ----------
    series : PriceSeries
        The realised prices (and demands).
    N : int
        Horizon: a window has ``N + 1`` rows.
    mode : str
        ``perfect`` or ``day_ahead``.
    tz : str
        The market's IANA time zone.

    """

    series: PriceSeries
    N: int
    mode: str = 'perfect'
    tz: str = DEFAULT_TZ
    _zone: ZoneInfo = field(init=False, repr=False, compare=False)
    _by_wall: Dict[Tuple[int, int], int] = field(init=False, repr=False, compare=False)
    _wall: Tuple[int, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, 'mode', forecast_mode(self.mode))
        if not isinstance(self.N, (int, np.integer)) or self.N < 0:
            raise ScenarioError(f'horizon N must be an integer >= 0, got {self.N}')
        zone = time_zone(self.tz)
        object.__setattr__(self, '_zone', zone)
        by_wall, walls = {}, []
        if self.mode == 'day_ahead':
            for i in range(self.series.steps):
                day, wall = _day_and_wall(self.series.instant(i), zone)
                by_wall.setdefault((day, wall), i)
                walls.append(wall)
        object.__setattr__(self, '_by_wall', by_wall)
        object.__setattr__(self, '_wall', tuple(walls))

    @property
    def steps(self) -> int:
        """Return the closed-loop steps the series supports: each needs ``N + 1`` rows."""
        return max(0, self.series.steps - self.N)

    def known_end(self, k: int) -> int:
        """Return the first step whose data are not known at step ``k`` (all: ``perfect``)."""
        if self.mode == 'perfect':
            return self.series.steps
        until = known_until(self.series.instant(k), self._zone)
        elapsed = (until - self.series.start).total_seconds()
        return min(self.series.steps, int(math.floor(elapsed / self.series.dt_s)))

    def indices(self, k: int) -> np.ndarray:
        """Return, for steps ``k..k+N``, the step whose realised data the forecast shows."""
        if not 0 <= k < self.steps:
            raise ScenarioError(f'step {k} has no window of {self.N + 1} rows in a series '
                                f'of {self.series.steps} steps')
        idx = np.arange(k, k + self.N + 1)
        end = self.known_end(k)
        if end >= k + self.N + 1:
            return idx
        last = (self.series.instant(end) - timedelta(seconds=1)).astimezone(self._zone)
        last_day = last.date().toordinal()
        first_of_last = self._by_wall.get((last_day, 0), 0)
        for j in range(max(0, end - k), self.N + 1):
            wall = self._wall[k + j]
            idx[j] = self._by_wall.get(
                (last_day, wall), self._by_wall.get((last_day, wall + 3600), first_of_last))
        return idx

    def window(self, k: int) -> np.ndarray:
        """Return the step data the controller plans on at step ``k``: ``(N + 1, n_w)``."""
        return self.series.w[self.indices(k)]


class OnForecast:
    """
    A closed-loop controller that plans on the forecast instead of the realised step data.

    The closed loop hands a controller the realised window ``w[k:k+N+1]`` at step ``k``; this
    adapter passes it :meth:`Forecaster.window` ``(k)`` instead, counting the steps from
    :meth:`reset` (the closed loop calls ``reset`` once, then ``step`` once per step in
    order). The plant and the stage cost still use the realised data.

    Parameters
    ----------
    controller : object
        Has ``name``, ``reset()`` and ``step(x, w_window)``.
    forecaster : Forecaster
        The windows it plans on.

    """

    def __init__(self, controller, forecaster: Forecaster):
        self.controller = controller
        self.forecaster = forecaster
        self.name = controller.name
        self._k = 0

    def reset(self) -> None:
        """Start again at step 0."""
        self._k = 0
        self.controller.reset()

    def step(self, x: np.ndarray, w_window: np.ndarray):
        """Return the controller's decision on the forecast of the current step."""
        decision = self.controller.step(x, self.forecaster.window(self._k))
        self._k += 1
        return decision


def _day_and_wall(instant: datetime, zone: ZoneInfo) -> Tuple[int, int]:
    """Return the local day (ordinal) and wall-clock seconds since local midnight."""
    local = instant.astimezone(zone)
    return local.date().toordinal(), local.hour * 3600 + local.minute * 60 + local.second


def forecast_prices(series: PriceSeries, k: int, N: int, mode: str = 'perfect',
                    tz: str = DEFAULT_TZ) -> np.ndarray:
    """
    Return the prices a controller plans on at step ``k``, for steps ``k..k+N``.

    One window of :class:`Forecaster` (build a :class:`Forecaster` once for many steps).

    Parameters
    ----------
    series : PriceSeries
        The realised prices.
    k : int
        The current step.
    N : int
        Horizon.
    mode : str
        ``perfect`` or ``day_ahead`` (``day-ahead``).
    tz : str
        The market's IANA time zone.

    Returns
    -------
    numpy.ndarray
        ``N + 1`` prices.

    """
    return Forecaster(series, N, mode, tz).window(k)[:, 0]
