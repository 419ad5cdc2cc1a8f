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

"""Price files with a ``demand`` column for the tests of the core, the CLIs and the nodes."""

import numpy as np


def write_demand_file(path, steps: int, seed: int):
    """
    Write ``steps`` half-hour rows of timestamp, price and demand from 2023-03-01 (UTC).

    The prices follow a daily sine around 1.5 with noise, the demands are uniform in
    ``[10, 90]`` per step (within ``u_max``), both drawn with ``seed``.

    Returns
    -------
    tuple of numpy.ndarray
        The prices and the demands written.

    """
    rng = np.random.default_rng(seed)
    hours = np.arange(steps) / 2.0
    prices = 1.5 + np.sin(2.0 * np.pi * (hours - 8.0) / 24.0) + 0.3 * rng.standard_normal(steps)
    demand = rng.uniform(10.0, 90.0, steps)
    rows = [f'2023-03-{1 + k // 48:02d}T{(k % 48) // 2:02d}:{30 * (k % 2):02d}:00Z,'
            f'{float(prices[k])!r},{float(demand[k])!r}' for k in range(steps)]
    path.write_text('timestamp,price,demand\n' + '\n'.join(rows) + '\n')
    return prices, demand
