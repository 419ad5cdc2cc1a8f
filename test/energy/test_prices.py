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

"""Price files: timestamped series onto control steps, DST days, gaps and bad input."""

from datetime import datetime, timedelta, timezone

import numpy as np
from pgmpc_ros.energy.errors import ScenarioError
from pgmpc_ros.energy.prices import (EPOCH, load_price_series, load_prices, parse_instant,
                                     PriceSeries, write_price_series)
import pytest

BRUSSELS_WINTER = timezone(timedelta(hours=1))
BRUSSELS_SUMMER = timezone(timedelta(hours=2))


def write_csv(path, header, rows):
    path.write_text(header + '\n' + ''.join(row + '\n' for row in rows))
    return path


def hourly_local_day(path, day, offsets, prices=None):
    """Write one local day of hourly rows: ``offsets`` lists each hour's UTC offset."""
    rows, t = [], datetime.fromisoformat(day + 'T00:00:00').replace(tzinfo=offsets[0])
    for h, offset in enumerate(offsets):
        price = prices[h] if prices is not None else 10.0 + h
        rows.append(f'{t.astimezone(offset).isoformat()},{price}')
        t += timedelta(hours=1)
    return write_csv(path, 'timestamp,price_eur_per_mwh', rows)


def test_spring_day_has_23_hours_and_46_half_hour_steps(tmp_path):
    # 2022-03-27: 02:00 local does not exist, 23 hourly rows
    offsets = [BRUSSELS_WINTER] * 2 + [BRUSSELS_SUMMER] * 21
    path = hourly_local_day(tmp_path / 'spring.csv', '2022-03-27', offsets)
    series = load_price_series(path)
    assert series.steps == 46
    assert series.start == datetime(2022, 3, 26, 23, tzinfo=timezone.utc)
    np.testing.assert_array_equal(series.prices, np.repeat(10.0 + np.arange(23), 2))


def test_autumn_day_has_25_hours_and_50_half_hour_steps(tmp_path):
    # 2022-10-30: 02:00 local happens twice (+02:00, then +01:00)
    offsets = [BRUSSELS_SUMMER] * 3 + [BRUSSELS_WINTER] * 22
    path = hourly_local_day(tmp_path / 'autumn.csv', '2022-10-30', offsets)
    lines = path.read_text().splitlines()
    assert lines[3].startswith('2022-10-30T02:00:00+02:00')
    assert lines[4].startswith('2022-10-30T02:00:00+01:00')
    series = load_price_series(path)
    assert series.steps == 50
    assert load_price_series(path, dt_s=3600.0).steps == 25
    assert series.instant(50) == datetime(2022, 10, 30, 23, tzinfo=timezone.utc)


def test_quarter_hours_average_onto_half_hours_exactly(tmp_path):
    start = datetime(2024, 1, 1, tzinfo=timezone.utc)
    quarters = np.arange(1.0, 17.0)       # 4 hours of 15-minute prices
    rows = [f'{(start + timedelta(minutes=15 * i)).isoformat()},{p}'
            for i, p in enumerate(quarters)]
    series = load_price_series(write_csv(tmp_path / 'q.csv', 'timestamp,price', rows))
    assert series.steps == 8
    np.testing.assert_array_equal(series.prices, quarters.reshape(8, 2).mean(axis=1))
    # energy-weighted: each step's price over its 30 minutes equals the quarters' sum
    assert series.prices.sum() * 1800.0 == quarters.sum() * 900.0
    hourly = load_price_series(tmp_path / 'q.csv', dt_s=3600.0)
    np.testing.assert_array_equal(hourly.prices, [2.5, 6.5, 10.5, 14.5])


def test_hours_hold_over_their_half_hours(tmp_path):
    start = datetime(2024, 1, 1, tzinfo=timezone.utc)
    prices = [82.02, -0.45, 67.07]
    rows = [f'{(start + timedelta(hours=i)).isoformat()},{p}' for i, p in enumerate(prices)]
    series = load_price_series(write_csv(tmp_path / 'h.csv', 'timestamp,price', rows),
                               scale=0.001)
    np.testing.assert_array_equal(series.prices, np.repeat(np.array(prices) * 0.001, 2))
    assert series.prices.sum() * 1800.0 == pytest.approx(sum(prices) * 0.001 * 3600.0)


def test_demand_column_is_energy_summed_onto_steps(tmp_path):
    start = datetime(2024, 1, 1, tzinfo=timezone.utc)
    rows = [f'{(start + timedelta(minutes=15 * i)).isoformat()},{1.0 + i},{5.0 + i}'
            for i in range(8)]
    path = write_csv(tmp_path / 'd.csv', 'timestamp,price,demand', rows)
    series = load_price_series(path)
    np.testing.assert_array_equal(series.demand, [11.0, 15.0, 19.0, 23.0])
    assert series.w.shape == (4, 2)
    hourly = load_price_series(write_csv(tmp_path / 'dh.csv', 'timestamp,price,demand', [
        '2024-01-01T00:00:00Z,1.0,40.0', '2024-01-01T01:00:00Z,2.0,60.0']))
    np.testing.assert_array_equal(hourly.demand, [20.0, 20.0, 30.0, 30.0])


def test_start_and_end_pick_the_period(tmp_path):
    start = datetime(2024, 1, 1, tzinfo=timezone.utc)
    rows = [f'{(start + timedelta(hours=i)).isoformat()},{float(i)}' for i in range(48)]
    path = write_csv(tmp_path / 'p.csv', 'timestamp,price', rows)
    series = load_price_series(path, start=parse_instant('2024-01-01T07:00:00+01:00'),
                               end=parse_instant('2024-01-01T12:00:00Z'))
    assert series.start == datetime(2024, 1, 1, 6, tzinfo=timezone.utc)
    np.testing.assert_array_equal(series.prices, np.repeat(np.arange(6.0, 12.0), 2))
    assert series.epoch_s(0) == (series.start - EPOCH).total_seconds()


def test_fill_hold_fills_gaps_and_counts_them(tmp_path):
    rows = ['2024-01-01T00:00:00Z,1.0', '2024-01-01T01:00:00Z,2.0',
            '2024-01-01T04:00:00Z,5.0']
    path = write_csv(tmp_path / 'gap.csv', 'timestamp,price', rows)
    with pytest.raises(ScenarioError, match=r'gap.csv:4: gap: 2 missing'):
        load_price_series(path)
    series = load_price_series(path, fill='hold')
    assert series.filled == 2
    np.testing.assert_array_equal(series.prices, np.repeat([1.0, 2.0, 2.0, 2.0, 5.0], 2))


def test_legacy_price_column_and_negative_prices(tmp_path):
    path = write_csv(tmp_path / 'legacy.csv', 'price', ['1.5', '-0.25', '2.0'])
    series = load_price_series(path)
    assert series.start == EPOCH and series.demand is None and series.filled == 0
    np.testing.assert_array_equal(series.prices, [1.5, -0.25, 2.0])
    np.testing.assert_array_equal(load_prices(path), [1.5, -0.25, 2.0])


def test_price_column_is_chosen_by_name_or_as_the_only_numeric_one(tmp_path):
    path = write_csv(tmp_path / 'two.csv', 'timestamp,zone,day_ahead,intraday',
                     ['2024-01-01T00:00:00Z,BE,1.0,3.0', '2024-01-01T01:00:00Z,BE,2.0,4.0'])
    with pytest.raises(ScenarioError, match='--price-column .*day_ahead, intraday'):
        load_price_series(path)
    series = load_price_series(path, column='intraday')
    np.testing.assert_array_equal(series.prices, [3.0, 3.0, 4.0, 4.0])
    assert series.source == 'two.csv:intraday'


BAD = {
    'stamp.csv': (['2024-01-01T00:00:00Z,1.0', 'yesterday,2.0'], ':3: timestamp', 'ISO 8601'),
    'naive.csv': (['2024-01-01T00:00:00,1.0', '2024-01-01T01:00:00,2.0'], ':2: timestamp',
                  'no UTC offset'),
    'repeat.csv': (['2024-01-01T00:00:00Z,1.0', '2024-01-01T01:00:00+01:00,2.0'], ':3:',
                   'repeats'),
    'back.csv': (['2024-01-01T01:00:00Z,1.0', '2024-01-01T00:00:00Z,2.0'], ':3:', 'goes back'),
    'gap.csv': (['2024-01-01T00:00:00Z,1', '2024-01-01T01:00:00Z,1',
                 '2024-01-01T03:00:00Z,1'], ':4:', 'gap: 1 missing'),
    'text.csv': (['2024-01-01T00:00:00Z,1.0', '2024-01-01T01:00:00Z,cheap'], ':3:',
                 'not a number'),
    'nan.csv': (['2024-01-01T00:00:00Z,nan', '2024-01-01T01:00:00Z,1.0'], ':2:', 'not finite'),
    'inf.csv': (['2024-01-01T00:00:00Z,1.0', '2024-01-01T01:00:00Z,-inf'], ':3:',
                'not finite'),
    'odd.csv': (['2024-01-01T00:00:00Z,1.0', '2024-01-01T01:00:00Z,1.0',
                 '2024-01-01T02:30:00Z,1.0'], ':4:', 'not a whole number'),
}


@pytest.mark.parametrize('name', sorted(BAD))
def test_bad_input_is_one_line_naming_file_and_line(tmp_path, name):
    rows, where, reason = BAD[name]
    path = write_csv(tmp_path / name, 'timestamp,price', rows)
    with pytest.raises(ScenarioError) as info:
        load_price_series(path)
    message = str(info.value)
    assert len(message.splitlines()) == 1
    assert message.startswith(f'{path}{where}') and reason in message


def test_period_outside_the_file_and_bad_arguments(tmp_path):
    path = write_csv(tmp_path / 'p.csv', 'timestamp,price',
                     ['2024-01-01T00:00:00Z,1.0', '2024-01-01T01:00:00Z,2.0'])
    with pytest.raises(ScenarioError, match='outside the file'):
        load_price_series(path, start=parse_instant('2023-12-31T00:00:00Z'))
    with pytest.raises(ScenarioError, match='no whole step'):
        load_price_series(path, end=parse_instant('2024-01-01T00:10:00Z'))
    with pytest.raises(ScenarioError, match='fill'):
        load_price_series(path, fill='linear')
    with pytest.raises(ScenarioError, match='whole number of seconds'):
        load_price_series(path, dt_s=0.5)
    legacy = write_csv(tmp_path / 'l.csv', 'price', ['1.0'])
    with pytest.raises(ScenarioError, match='need a timestamp column'):
        load_price_series(legacy, start=parse_instant('2024-01-01T00:00:00Z'))


def test_series_is_frozen_and_checks_its_data():
    series = PriceSeries(EPOCH, 1800.0, [1.0, 2.0])
    with pytest.raises(ValueError):
        series.prices[0] = 5.0
    with pytest.raises(ScenarioError, match='timezone-aware'):
        PriceSeries(datetime(2024, 1, 1), 1800.0, [1.0])
    with pytest.raises(ScenarioError, match='finite'):
        PriceSeries(EPOCH, 1800.0, [1.0, float('nan')])
    with pytest.raises(ScenarioError, match='demand has 1 steps'):
        PriceSeries(EPOCH, 1800.0, [1.0, 2.0], demand=[40.0])


def test_written_series_reads_back_exactly(tmp_path):
    start = parse_instant('2022-10-30T00:00:00+02:00')
    prices = np.array([0.1, -0.0004451, 1 / 3, 2.5e-7] * 13)[:50]
    series = PriceSeries(start, 1800.0, prices, demand=np.linspace(30.0, 45.0, 50))
    path = tmp_path / 'series.csv'
    write_price_series(path, series)
    back = load_price_series(path)
    assert back.start == series.start and back.steps == 50
    np.testing.assert_array_equal(back.prices, series.prices)
    np.testing.assert_array_equal(back.demand, series.demand)
