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
The seeded generator of the default 24-day price profile (PROVISIONAL, being calibrated).

The paper publishes neither its price profile nor ``x(0)``. The default profile is made
here, deterministically from a seed, and shipped as ``config/default_prices.csv``; the code
never needs the file, it regenerates the same numbers.
"""

import argparse

import numpy as np

DEFAULT_SEED = 2026
DEFAULT_X0 = (1200.0, 16800.0)
STEPS_PER_DAY = 48
#: Rows in the shipped profile: 24 days plus one day of forecast beyond the episode.
DEFAULT_ROWS = 1152 + 48 + 1


def generate_prices(rows: int = DEFAULT_ROWS, seed: int = DEFAULT_SEED) -> np.ndarray:
    """Return a seeded price profile of ``rows`` half-hour steps."""
    rng = np.random.default_rng(seed)
    k = np.arange(rows)
    day = k // STEPS_PER_DAY
    regime = np.where((day // 4) % 2 == 0, 1.3, 2.6)
    p = regime + 0.6 * np.sin(2 * np.pi * k / STEPS_PER_DAY) + 0.1 * rng.standard_normal(rows)
    return np.round(np.maximum(p, 0.05), 6)


def default_prices() -> np.ndarray:
    """Return the default profile (equal to ``config/default_prices.csv``)."""
    return generate_prices()


def main(args=None) -> int:
    """Write the default profile as CSV: ``python -m pgmpc_ros.core.price_profile OUT``."""
    from pgmpc_ros.core.scenario import write_prices
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('out', help='CSV file to write')
    ns = parser.parse_args(args)
    write_prices(ns.out, default_prices())
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
