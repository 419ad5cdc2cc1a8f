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
The seeded generator of the default 24-day price profile and the default initial state.

The paper publishes neither its price profile nor ``x(0)``. The default profile is made
here, deterministically from :data:`DEFAULT_SEED`, and shipped as
``config/default_prices.csv`` (the code never needs the file: it regenerates the same
numbers). One row is one step of 0.5 h; the price of step ``k`` on day ``d = k // 48`` at
hour ``h`` is

``p(k) = level(d) - DAILY_AMPLITUDE * cos(2 pi (h - TROUGH_HOUR) / 24) + NOISE_STD * n(k)``

rounded to 6 decimals (so the CSV is exact) and floored at :data:`PRICE_FLOOR` (never
active for the default constants):

* ``level(d)``: multi-day regimes, alternately cheap (:data:`CHEAP_LEVEL`) and expensive
  (:data:`EXPENSIVE_LEVEL`), lasting :data:`REGIME_DAYS` days each (cheap first; the
  calendar repeats beyond its end). Each regime's level is shifted by a seeded normal draw
  of standard deviation :data:`LEVEL_JITTER`. Regimes last 2 to 4 days, longer than the
  one-day horizon ``N = 48``, and the calendar ends with an expensive regime.
* a daily cycle: cheapest at :data:`TROUGH_HOUR` (04:00), dearest twelve hours later.
* ``n(k)``: seeded AR(1) noise of unit variance and lag-one correlation
  :data:`NOISE_CORRELATION`.

What the shape makes true (the paper's claims):

* prices vary, so no steady state is worth steering to: a steady state keeps both batteries
  at constant energy and costs at least the grid-only cost ``E_ref * sum p(k)``, more than
  twice the optimum here;
* cheap regimes stay below the policy threshold ``p_bar = 2`` and expensive ones above it,
  so the rule policy charges the large battery through cheap regimes and discharges it
  through expensive ones;
* within the 48-step horizon the small battery (round trip 0.98, 2376 deliverable, more
  than a day's 1920 of demand) is always the better store, so standard MPC cycles it daily
  and almost never charges the large one (round trip 0.90): it cannot see the next
  regime. PG-MPC, guided by the policy's terminal centre, uses both.

How the constants were found: the calendar, the trough hour, the noise and the jitter
were fixed first for plausibility; then :data:`CHEAP_LEVEL`, :data:`EXPENSIVE_LEVEL`,
:data:`DAILY_AMPLITUDE` and ``x2(0)`` were fitted, with :data:`DEFAULT_SEED`, by a few
Newton steps on a finite-difference Jacobian of the four closed-loop totals (paper setup,
1152 steps, cvxpy/Clarabel solver) towards the paper's: optimum 50527, PG-MPC 53245,
rule policy 70532, standard MPC 78104; then rounded to two decimals (``x2(0)`` to 20 % of
the capacity). Roughly: the cheap level moves all four totals, the expensive level moves
standard MPC (the optimum and the policy never buy in expensive regimes), the amplitude
moves the optimum and MPC (daily arbitrage) but not the policy, and ``x2(0)`` moves the
optimum and MPC (they spend it) but barely the policy. Measured on the default profile:
optimum 50671, PG-MPC 53219, rule policy 70653, standard MPC 78181 (within 0.3 %; the
same with the Clarabel, cvxpy and CasADi backends, and with prices perturbed by 1e-3). The
fit is for this seed: the same constants with seeds 1, 3 and 4 put every total within 2.5 %
of the paper's, seed 2 puts PG-MPC 6.3 % above.
"""

import argparse
from dataclasses import dataclass
import sys
from typing import Tuple

import numpy as np

from pgmpc_ros.energy.prices import write_prices

#: Seed of the default profile (level jitter first, then the noise).
DEFAULT_SEED = 2026
#: Default initial state ``(x1, x2)``: small battery half full, large battery 20 % full.
DEFAULT_X0 = (1200.0, 6720.0)
#: Half-hour steps per day.
STEPS_PER_DAY = 48
#: Rows in the shipped profile: 24 days, one day of forecast for ``N = 48``, and one more.
DEFAULT_ROWS = 1152 + 48 + 1

#: Mean price of a cheap regime (below the policy threshold ``p_bar = 2`` all day).
CHEAP_LEVEL = 1.50
#: Mean price of an expensive regime (above ``p_bar`` all day).
EXPENSIVE_LEVEL = 3.07
#: Half the peak-to-trough swing of the daily cycle.
DAILY_AMPLITUDE = 0.27
#: Hour of the day with the lowest price.
TROUGH_HOUR = 4.0
#: Regime lengths in days, alternately cheap and expensive, cheap first (24 days).
REGIME_DAYS = (3, 3, 2, 4, 3, 3, 3, 3)
#: Standard deviation of the per-regime shift of the level.
LEVEL_JITTER = 0.03
#: Standard deviation of the half-hourly noise.
NOISE_STD = 0.05
#: Lag-one correlation of the AR(1) noise.
NOISE_CORRELATION = 0.7
#: Lowest price the generator emits.
PRICE_FLOOR = 0.05
#: Decimals kept, so that the CSV written with ``repr`` round-trips exactly.
DECIMALS = 6


@dataclass(frozen=True)
class PriceShape:
    """
    The named constants of the profile (defaults: the calibrated module constants).

    Attributes
    ----------
    cheap_level, expensive_level : float
        Mean price of a cheap and of an expensive regime.
    daily_amplitude : float
        Half the peak-to-trough swing of the daily cycle.
    trough_hour : float
        Hour of the day with the lowest price.
    regime_days : tuple of int
        Regime lengths in days, alternately cheap and expensive, cheap first.
    level_jitter : float
        Standard deviation of the per-regime level shift.
    noise_std, noise_correlation : float
        Standard deviation and lag-one correlation of the AR(1) noise.
    price_floor : float
        Lowest price emitted.

    """

    cheap_level: float = CHEAP_LEVEL
    expensive_level: float = EXPENSIVE_LEVEL
    daily_amplitude: float = DAILY_AMPLITUDE
    trough_hour: float = TROUGH_HOUR
    regime_days: Tuple[int, ...] = REGIME_DAYS
    level_jitter: float = LEVEL_JITTER
    noise_std: float = NOISE_STD
    noise_correlation: float = NOISE_CORRELATION
    price_floor: float = PRICE_FLOOR

    def __post_init__(self):
        if not self.regime_days or any(int(n) < 1 for n in self.regime_days):
            raise ValueError(f'regime_days must be positive day counts, got {self.regime_days}')
        if not (-1.0 < self.noise_correlation < 1.0):
            raise ValueError(
                f'noise_correlation must lie in (-1, 1), got {self.noise_correlation}')
        for name in ('daily_amplitude', 'level_jitter', 'noise_std', 'price_floor'):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) >= 0.0):
                raise ValueError(f'{name} must be finite and >= 0, got {getattr(self, name)}')


def regime_levels(days: int, shape: PriceShape, rng: np.random.Generator) -> np.ndarray:
    """Return ``level(d)`` for ``d = 0 .. days-1``: the jittered level of each day's regime."""
    levels = np.empty(days)
    day, regime = 0, 0
    while day < days:
        length = int(shape.regime_days[regime % len(shape.regime_days)])
        mean = shape.cheap_level if regime % 2 == 0 else shape.expensive_level
        levels[day:day + length] = mean + shape.level_jitter * rng.standard_normal()
        day += length
        regime += 1
    return levels


def daily_cycle(k: np.ndarray, shape: PriceShape) -> np.ndarray:
    """Return ``-A cos(2 pi (h(k) - trough_hour) / 24)`` with ``h(k)`` the hour of step ``k``."""
    hour = (np.asarray(k) % STEPS_PER_DAY) * (24.0 / STEPS_PER_DAY)
    return -shape.daily_amplitude * np.cos(2.0 * np.pi * (hour - shape.trough_hour) / 24.0)


def ar1_noise(rows: int, shape: PriceShape, rng: np.random.Generator) -> np.ndarray:
    """Return unit-variance AR(1) noise ``n(k) = c n(k-1) + sqrt(1 - c^2) e(k)``, ``n(-1) = 0``."""
    c = shape.noise_correlation
    innovations = np.sqrt(1.0 - c * c) * rng.standard_normal(rows)
    noise = np.empty(rows)
    previous = 0.0
    for k in range(rows):
        previous = c * previous + innovations[k]
        noise[k] = previous
    return noise


def generate_prices(rows: int = DEFAULT_ROWS, seed: int = DEFAULT_SEED,
                    shape: PriceShape = PriceShape()) -> np.ndarray:
    """
    Return a seeded price profile of ``rows`` half-hour steps (see the module docstring).

    Parameters
    ----------
    rows : int
        Number of steps.
    seed : int
        Seed of :func:`numpy.random.default_rng` (level jitter first, then the noise).
    shape : PriceShape
        The constants of the shape.

    Returns
    -------
    numpy.ndarray
        ``p(0 .. rows-1)``, finite, ``>= shape.price_floor``, rounded to 6 decimals.

    """
    rows = int(rows)
    if rows < 1:
        raise ValueError(f'rows must be >= 1, got {rows}')
    rng = np.random.default_rng(seed)
    k = np.arange(rows)
    levels = regime_levels(-(-rows // STEPS_PER_DAY), shape, rng)
    prices = (levels[k // STEPS_PER_DAY] + daily_cycle(k, shape)
              + shape.noise_std * ar1_noise(rows, shape, rng))
    return np.round(np.maximum(prices, shape.price_floor), DECIMALS)


def default_prices() -> np.ndarray:
    """Return the default profile (equal to ``config/default_prices.csv``)."""
    return generate_prices()


def main(args=None) -> int:
    """Write a profile as CSV: ``python -m pgmpc_ros.energy.price_profile OUT [--seed S]``."""
    parser = argparse.ArgumentParser(
        description='Write the seeded price profile (header price, one row per 0.5 h step).')
    parser.add_argument('out', help='CSV file to write')
    parser.add_argument('--seed', type=int, default=DEFAULT_SEED,
                        help=f'generator seed (default {DEFAULT_SEED})')
    parser.add_argument('--rows', type=int, default=DEFAULT_ROWS,
                        help=f'number of steps (default {DEFAULT_ROWS})')
    ns = parser.parse_args(args)
    if ns.rows < 1:
        print(f'error: --rows must be >= 1, got {ns.rows}', file=sys.stderr)
        return 2
    try:
        write_prices(ns.out, generate_prices(ns.rows, ns.seed))
    except OSError as exc:
        print(f'error: cannot write {ns.out}: {exc.strerror or exc}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
