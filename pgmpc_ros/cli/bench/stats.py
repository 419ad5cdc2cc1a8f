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
Statistics of the benchmark's timings: percentiles, medians, fitted exponents, agreement.

Every benchmark reports the same statistics, so a row of one table reads like a row of
another: ``p50``, ``p95`` and ``max`` in ms over the timed solves, ratios of medians, and
the exponent ``k`` of a least-squares fit ``t ~ N^k`` on a log-log scale.
"""

from typing import Dict, Sequence

import numpy as np


def percentiles(seconds: Sequence[float]) -> Dict[str, float]:
    """
    Return ``p50``, ``p95`` and ``max`` in ms and the sample size.

    Parameters
    ----------
    seconds : sequence of float
        Timings in seconds (at least one).

    Returns
    -------
    dict
        ``p50_ms``, ``p95_ms``, ``max_ms`` and ``n``.

    """
    ms = np.asarray(seconds, dtype=float) * 1e3
    return {'p50_ms': float(np.percentile(ms, 50)), 'p95_ms': float(np.percentile(ms, 95)),
            'max_ms': float(ms.max()), 'n': int(ms.size)}


def p50_ms(seconds: Sequence[float]) -> float:
    """Return the median of ``seconds`` in ms."""
    return float(np.median(seconds) * 1e3)


def fit_exponent(N: Sequence[int], values: Sequence[float]) -> float:
    r"""
    Return ``k`` of the least-squares fit ``values ~ N^k`` (NaN for fewer than two points).

    .. math:: \log t = k \log N + c
    """
    if len(N) < 2:
        return float('nan')
    return float(np.polyfit(np.log(N), np.log(values), 1)[0])


def median_ratio(num: Sequence[float], den: Sequence[float]) -> float:
    """Return the median of the element-wise ratios ``num / den`` (paired runs)."""
    return float(np.median(np.asarray(num, float) / np.asarray(den, float)))


def rel_diff(a: float, b: float, scale: float) -> float:
    """Return ``|a - b| / max(|b|, scale)``: two optima compared, ``scale`` their magnitude."""
    return abs(a - b) / max(abs(b), scale)
