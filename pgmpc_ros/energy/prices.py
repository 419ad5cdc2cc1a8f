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
Price files: read market price series onto the control steps, and write price profiles.

Two CSV layouts are read:

* a ``price`` column, one row per control step (the synthetic profiles; step 0 is the UNIX
  epoch, so a clock started at the first step's instant starts at 0);
* a ``timestamp`` column (ISO 8601 with a UTC offset or ``Z``) and one price column: each
  price holds over its interval, from its timestamp to the next (15, 30, 60 minutes: one
  interval per file). The intervals are mapped onto control steps of ``dt_s`` seconds: a
  step inside one interval takes its price, a step that spans several takes their
  time-weighted mean. Time is UTC inside, so daylight-saving days (23 or 25 hours of local
  time) need nothing special.

Both may carry a ``demand`` column: the energy drawn over the row's interval (one step in the
first layout), summed time-weighted onto the steps. Bad input raises
:class:`~pgmpc_ros.energy.errors.ScenarioError` with one line ``FILE:LINE: reason``.
"""

import csv
from dataclasses import dataclass
from datetime import datetime, timedelta, timezone
import math
from pathlib import Path
from typing import List, Optional, Sequence

import numpy as np

from pgmpc_ros.energy.errors import ScenarioError

#: Instant of step 0 of a file without timestamps.
EPOCH = datetime(1970, 1, 1, tzinfo=timezone.utc)
#: Default control step in seconds (30 minutes).
DEFAULT_DT_S = 1800.0
#: Values of ``fill``: None (a gap is an error) or ``'hold'`` (the last price holds over it).
FILL_MODES = ('hold',)
TIMESTAMP = 'timestamp'
DEMAND = 'demand'


@dataclass(frozen=True)
class PriceSeries:
    """
    Prices (and optionally demands) on the control steps, with the real instant of each step.

    Attributes
    ----------
    start : datetime.datetime
        Instant of step 0, timezone-aware, in UTC.
    dt_s : float
        Control step in seconds.
    prices : numpy.ndarray
        ``p(k)``, one per step (read-only).
    demand : numpy.ndarray or None
        ``e(k)``, energy per step (read-only), or None: the model's ``e_ref`` holds.
    source : str
        Where the series came from (file name and column), for reports.
    filled : int
        Intervals of the file that were missing and filled by ``fill='hold'``.

    """

    start: datetime
    dt_s: float
    prices: np.ndarray
    demand: Optional[np.ndarray] = None
    source: str = ''
    filled: int = 0

    def __post_init__(self):
        if not isinstance(self.start, datetime) or self.start.utcoffset() is None:
            raise ScenarioError(f'start must be a timezone-aware datetime, got {self.start!r}')
        object.__setattr__(self, 'start', self.start.astimezone(timezone.utc))
        if not (math.isfinite(self.dt_s) and self.dt_s > 0.0):
            raise ScenarioError(f'dt_s must be finite and > 0, got {self.dt_s}')
        object.__setattr__(self, 'dt_s', float(self.dt_s))
        prices = _frozen(self.prices, 'prices')
        object.__setattr__(self, 'prices', prices)
        if self.demand is not None:
            demand = _frozen(self.demand, 'demand')
            if demand.shape != prices.shape:
                raise ScenarioError(f'demand has {demand.size} steps, prices {prices.size}')
            object.__setattr__(self, 'demand', demand)

    @property
    def steps(self) -> int:
        """Return the number of control steps."""
        return int(self.prices.size)

    def instant(self, k: int) -> datetime:
        """Return the UTC instant at which step ``k`` starts."""
        return self.start + timedelta(seconds=k * self.dt_s)

    def epoch_s(self, k: int = 0) -> float:
        """Return the UNIX time in seconds at which step ``k`` starts."""
        return (self.start - EPOCH).total_seconds() + k * self.dt_s

    @property
    def w(self) -> np.ndarray:
        """Return the step data: rows ``(p(k),)``, or ``(p(k), e(k))`` with a demand."""
        if self.demand is None:
            return self.prices.reshape(-1, 1)
        return np.column_stack([self.prices, self.demand])


def _frozen(values, name: str) -> np.ndarray:
    arr = np.array(values, dtype=float).reshape(-1)
    if not np.all(np.isfinite(arr)):
        raise ScenarioError(f'{name} must be finite')
    arr.setflags(write=False)
    return arr


def parse_instant(text: str, what: str = 'timestamp') -> datetime:
    """
    Parse an ISO 8601 instant with a UTC offset or ``Z`` into an aware UTC datetime.

    Raises
    ------
    ScenarioError
        Not ISO 8601, or no UTC offset (a local time without one is ambiguous).

    """
    text = text.strip()
    try:
        value = datetime.fromisoformat(text[:-1] + '+00:00' if text[-1:] in 'zZ' and text
                                       else text)
    except ValueError:
        raise ScenarioError(f'{what} {text!r} is not ISO 8601') from None
    if value.utcoffset() is None:
        raise ScenarioError(f'{what} {text!r} has no UTC offset (add +01:00 or Z)')
    return value.astimezone(timezone.utc)


@dataclass(frozen=True)
class _Table:
    """The rows of a price file: per row its line, timestamp text, price and demand cells."""

    path: Path
    header: List[str]
    lines: List[int]
    rows: List[List[str]]


def _read_table(path: Path) -> _Table:
    if not path.is_file():
        raise ScenarioError(f'price file not found: {path}')
    header, lines, rows = None, [], []
    try:
        # utf-8-sig: a byte-order mark (as spreadsheet programs write) is not part of the
        # header.
        with path.open(newline='', encoding='utf-8-sig') as handle:
            reader = csv.reader(handle)
            for row in reader:
                if not any(cell.strip() for cell in row):
                    continue
                if header is None:
                    header = [cell.strip().lower() for cell in row]
                    continue
                lines.append(reader.line_num)
                rows.append(row)
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ScenarioError(f'cannot read price file {path}: {exc}') from None
    if header is None:
        raise ScenarioError(f'price file is empty: {path}')
    if not rows:
        raise ScenarioError(f'{path}:2: price file has a header but no prices')
    return _Table(path, header, lines, rows)


def _price_column(table: _Table, column: Optional[str]) -> int:
    """Return the index of the price column: ``column``, ``price``, or the only numeric one."""
    header, where = table.header, f'{table.path}:1'
    if column is not None:
        if column.strip().lower() not in header:
            raise ScenarioError(f'{where}: no column {column!r} (columns: {", ".join(header)})')
        return header.index(column.strip().lower())
    if TIMESTAMP not in header:
        if 'price' not in header:
            raise ScenarioError(f"{where}: no 'price' or 'timestamp' column in the header")
        return header.index('price')
    first = table.rows[0]
    numeric = []
    for i, name in enumerate(header):
        if name in (TIMESTAMP, DEMAND) or i >= len(first):
            continue
        try:
            float(first[i])
        except ValueError:
            continue
        numeric.append(i)
    if len(numeric) != 1:
        found = ', '.join(header[i] for i in numeric) or 'none'
        raise ScenarioError(f'{where}: choose the price column with --price-column '
                            f'(numeric columns besides timestamp and demand: {found})')
    return numeric[0]


def _number(table: _Table, r: int, col: int, what: str) -> float:
    row, line = table.rows[r], table.lines[r]
    cell = row[col].strip() if col < len(row) else ''
    try:
        value = float(cell)
    except ValueError:
        raise ScenarioError(f'{table.path}:{line}: {what} {cell!r} is not a number') from None
    if not math.isfinite(value):
        raise ScenarioError(f'{table.path}:{line}: {what} {cell!r} is not finite')
    return value


def _column(table: _Table, col: Optional[int], what: str) -> Optional[np.ndarray]:
    if col is None:
        return None
    return np.array([_number(table, r, col, what) for r in range(len(table.rows))])


def _instants(table: _Table) -> np.ndarray:
    """Return the timestamps as integer UNIX seconds (exact arithmetic on the intervals)."""
    col = table.header.index(TIMESTAMP)
    out = np.empty(len(table.rows), dtype=np.int64)
    for r, row in enumerate(table.rows):
        cell = row[col] if col < len(row) else ''
        try:
            instant = parse_instant(cell)
        except ScenarioError as exc:
            raise ScenarioError(f'{table.path}:{table.lines[r]}: {exc}') from None
        seconds = (instant - EPOCH).total_seconds()
        if seconds != int(seconds):
            raise ScenarioError(f'{table.path}:{table.lines[r]}: timestamp {cell.strip()!r} '
                                'is not on a whole second')
        out[r] = int(seconds)
    return out


def _interval(table: _Table, t: np.ndarray) -> int:
    """Return the file's interval in seconds (its smallest step) after checking the order."""
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        r = int(bad[0]) + 1
        verb = 'repeats' if steps[bad[0]] == 0 else 'goes back from'
        raise ScenarioError(f'{table.path}:{table.lines[r]}: timestamp '
                            f'{_iso(t[r])} {verb} the one before ({_iso(t[r - 1])})')
    if not steps.size:
        raise ScenarioError(f'{table.path}:{table.lines[0]}: one timestamp gives no interval: '
                            'at least two rows are needed')
    interval = int(steps.min())
    odd = np.flatnonzero(steps % interval)
    if odd.size:
        r = int(odd[0]) + 1
        raise ScenarioError(f'{table.path}:{table.lines[r]}: {steps[odd[0]]} s since the row '
                            f'before is not a whole number of {interval} s intervals')
    return interval


def _iso(seconds) -> str:
    return (EPOCH + timedelta(seconds=int(seconds))).isoformat().replace('+00:00', 'Z')


def _fill_gaps(table: _Table, t: np.ndarray, interval: int, columns: list,
               fill: Optional[str]) -> tuple:
    """Return the columns on the regular grid of ``interval`` and the number of filled rows."""
    counts = np.diff(t) // interval
    gaps = np.flatnonzero(counts > 1)
    if not gaps.size:
        return columns, 0
    if fill is None:
        r = int(gaps[0]) + 1
        raise ScenarioError(f'{table.path}:{table.lines[r]}: gap: {int(counts[gaps[0]]) - 1} '
                            f'missing interval(s) of {interval} s after {_iso(t[r - 1])} '
                            '(--fill hold holds the last price over gaps)')
    repeats = np.append(counts, 1)
    filled = int(repeats.sum()) - repeats.size
    return [None if c is None else np.repeat(c, repeats) for c in columns], filled


def _on_steps(values: np.ndarray, interval: int, offset: int, dt: int, steps: int,
              mean: bool) -> np.ndarray:
    """
    Map values holding over intervals onto control steps, exactly.

    Both grids are refined to their common divisor ``g``; each step is then the mean (prices)
    or the sum (energies) of its ``dt / g`` pieces. Prices equal over a step stay
    bit-identical, and sums over whole days are those of the file.
    """
    g = math.gcd(interval, dt, offset)
    fine = np.repeat(values, interval // g)[offset // g:offset // g + steps * (dt // g)]
    pieces = fine.reshape(steps, dt // g)
    if mean:
        return pieces.mean(axis=1)
    return pieces.sum(axis=1) * (g / interval)


def _period(table: _Table, t0: int, t_end: int, dt: int, start, end) -> tuple:
    """Return ``(offset, steps)``: the first step's offset from ``t0`` and the step count."""
    first = t0 if start is None else int((start - EPOCH).total_seconds())
    last = t_end if end is None else min(t_end, int((end - EPOCH).total_seconds()))
    if first < t0 or first >= t_end:
        raise ScenarioError(f'{table.path}: --start {_iso(first)} is outside the file '
                            f'({_iso(t0)} to {_iso(t_end)})')
    steps = (last - first) // dt
    if steps < 1:
        raise ScenarioError(f'{table.path}: no whole step of {dt} s between {_iso(first)} '
                            f'and {_iso(last)}')
    return first - t0, int(steps)


def _seconds(dt_s: float) -> int:
    if not (math.isfinite(dt_s) and dt_s >= 1.0 and dt_s == int(dt_s)):
        raise ScenarioError(f'the control step must be a whole number of seconds >= 1, '
                            f'got {dt_s}')
    return int(dt_s)


def load_price_series(path, column: Optional[str] = None, scale: float = 1.0,
                      dt_s: float = DEFAULT_DT_S, start: Optional[datetime] = None,
                      end: Optional[datetime] = None,
                      fill: Optional[str] = None) -> PriceSeries:
    """
    Read a price file onto control steps of ``dt_s`` seconds.

    Parameters
    ----------
    path : str or pathlib.Path
        The CSV file (see the module docstring for the two layouts).
    column : str, optional
        The price column; default ``price`` without timestamps, else the only numeric
        column besides ``timestamp`` and ``demand``.
    scale : float
        Factor on every price (0.001: EUR/MWh to EUR/kWh); demands are not scaled.
    dt_s : float
        Control step in seconds (whole seconds).
    start, end : datetime.datetime, optional
        Aware instants: the steps from ``start`` (default: the first timestamp) that end by
        ``end`` (default: the end of the file's last interval). Timestamped files only.
    fill : {None, 'hold'}
        None: a gap (a missing interval) is an error; ``'hold'``: the price (and demand)
        before a gap holds over it, counted in :attr:`PriceSeries.filled`.

    Returns
    -------
    PriceSeries
        The steps.

    Raises
    ------
    ScenarioError
        One line ``FILE:LINE: reason``: missing or empty file, no price column, an
        unparseable timestamp, one that repeats an instant or goes back, a gap (without
        ``fill``), a price or demand that is not a finite number, a period outside the file.

    """
    if fill is not None and fill not in FILL_MODES:
        raise ScenarioError(f'fill must be one of {", ".join(FILL_MODES)} or None, got {fill!r}')
    if not (isinstance(scale, (int, float)) and math.isfinite(scale)):
        raise ScenarioError(f'the price scale must be a finite number, got {scale!r}')
    dt = _seconds(dt_s)
    path = Path(path)
    table = _read_table(path)
    col = _price_column(table, column)
    source = f'{path.name}:{table.header[col]}'
    demand_col = table.header.index(DEMAND) if DEMAND in table.header else None
    prices = _column(table, col, 'price') * float(scale)
    demand = _column(table, demand_col, 'demand')
    if TIMESTAMP not in table.header:
        if start is not None or end is not None:
            raise ScenarioError(f'{path}:1: --start and --end need a timestamp column')
        return PriceSeries(EPOCH, float(dt), prices, demand, source)
    t = _instants(table)
    interval = _interval(table, t)
    (prices, demand), filled = _fill_gaps(table, t, interval, [prices, demand], fill)
    offset, steps = _period(table, int(t[0]), int(t[-1]) + interval, dt, start, end)
    step_prices = _on_steps(prices, interval, offset, dt, steps, mean=True)
    step_demand = (None if demand is None
                   else _on_steps(demand, interval, offset, dt, steps, mean=False))
    return PriceSeries(EPOCH + timedelta(seconds=int(t[0]) + offset), float(dt), step_prices,
                       step_demand, source, filled)


def load_prices(path) -> np.ndarray:
    """
    Return the prices of a price file on 30-minute steps (see :func:`load_price_series`).

    Raises
    ------
    ScenarioError
        The file is missing or malformed (the message names the file and line).

    """
    return np.array(load_price_series(path).prices)


def write_price_series(path, series: PriceSeries) -> None:
    """
    Write a series as a timestamped CSV (one row per step, UTC, ``repr`` precision).

    :func:`load_price_series` with the series' ``dt_s`` reads it back exactly, start
    instant, prices and demands: a process that reads price files (the plant node) sees the
    steps a command computed.
    """
    with Path(path).open('w', newline='') as handle:
        handle.write('timestamp,price' + (',demand' if series.demand is not None else '')
                     + '\n')
        for k, price in enumerate(series.prices.tolist()):
            row = f'{_iso(series.epoch_s(k))},{price!r}'
            if series.demand is not None:
                row += f',{float(series.demand[k])!r}'
            handle.write(row + '\n')


def write_prices(path, prices: Sequence[float]) -> None:
    """Write prices as a CSV with the header ``price`` (``repr`` precision, exact round trip)."""
    with Path(path).open('w', newline='') as handle:
        handle.write('price\n')
        for value in prices:
            handle.write(f'{float(value)!r}\n')
