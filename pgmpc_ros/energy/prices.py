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

"""Price files: read and write the CSV price profiles of the energy example."""

from array import array
import csv
import math
from pathlib import Path
from typing import Sequence

import numpy as np

from pgmpc_ros.energy.errors import ScenarioError


def load_prices(path) -> np.ndarray:
    """
    Read a price CSV: a header row with a column ``price``, then one row per step.

    Parameters
    ----------
    path : str or pathlib.Path
        The CSV file.

    Returns
    -------
    numpy.ndarray
        The prices, finite and non-negative.

    Raises
    ------
    ScenarioError
        Missing or empty file, no ``price`` column, or a price that is not a finite
        non-negative number (the message names the line).

    """
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f'price file not found: {path}')
    try:
        # utf-8-sig: a byte-order mark (as spreadsheet programs write) is not part of the
        # header. Read row by row into an array of doubles: a long file costs 8 bytes a
        # price, not a Python list per row.
        with path.open(newline='', encoding='utf-8-sig') as handle:
            return _read_prices(csv.reader(handle), path)
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ScenarioError(f'cannot read price file {path}: {exc}') from None


def _read_prices(reader, path: Path) -> np.ndarray:
    """Return the ``price`` column of the CSV rows of ``reader`` (see :func:`load_prices`)."""
    col = None
    prices = array('d')
    for row in reader:
        if not any(cell.strip() for cell in row):
            continue
        if col is None:
            header = [cell.strip().lower() for cell in row]
            if 'price' not in header:
                raise ScenarioError(f"price file has no 'price' column in its header: {path}")
            col = header.index('price')
            continue
        line = reader.line_num
        cell = row[col].strip() if col < len(row) else ''
        try:
            value = float(cell)
        except ValueError:
            raise ScenarioError(f'{path}:{line}: price {cell!r} is not a number') from None
        if not math.isfinite(value):
            raise ScenarioError(f'{path}:{line}: price {cell!r} is not finite')
        if value < 0.0:
            raise ScenarioError(f'{path}:{line}: price {value} is negative')
        prices.append(value)
    if col is None:
        raise ScenarioError(f'price file is empty: {path}')
    if not prices:
        raise ScenarioError(f'price file has a header but no prices: {path}')
    return np.frombuffer(prices, dtype=float).copy()


def write_prices(path, prices: Sequence[float]) -> None:
    """Write prices as a CSV with the header ``price`` (``repr`` precision, exact round trip)."""
    with Path(path).open('w', newline='') as handle:
        handle.write('price\n')
        for value in prices:
            handle.write(f'{float(value)!r}\n')
