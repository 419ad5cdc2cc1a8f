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
The market flags of ``pgmpc_tune`` and ``pgmpc_backtest``: a price history and a site.

``--prices FILE`` (timestamped, see :func:`pgmpc_ros.energy.prices.load_price_series`),
``--price-column``, ``--price-scale``, ``--fill hold``, ``--params-file YAML`` (the nodes'
format), ``--start ISO``, ``--end ISO`` and ``--forecast perfect|day-ahead`` give a
:class:`~pgmpc_ros.energy.backtest.Period`: the whole file is read, so the prices before
``--start`` are the guide policy's record.
"""

import argparse
from typing import Tuple

from pgmpc_ros.energy.backtest import market_period, Period
from pgmpc_ros.energy.forecast import forecast_mode
from pgmpc_ros.energy.prices import FILL_MODES, load_price_series, parse_instant
from pgmpc_ros.energy.site_config import load_site, PLANT_NODE, SiteConfig


def add_market_arguments(parser: argparse.ArgumentParser, forecast_default: str) -> None:
    """Add the price, site and period flags to ``parser``."""
    parser.add_argument('--prices', metavar='FILE', required=True,
                        help='price CSV (a timestamp column with UTC offsets, or a price '
                             'column per step)')
    parser.add_argument('--price-column', metavar='NAME',
                        help='price column (default: the only numeric one)')
    parser.add_argument('--price-scale', metavar='S', type=float, default=1.0,
                        help='factor on every price (0.001: EUR/MWh to EUR/kWh)')
    parser.add_argument('--fill', choices=FILL_MODES,
                        help='hold the last price over missing intervals (default: an error)')
    parser.add_argument('--params-file', metavar='YAML',
                        help="the site's parameters in the nodes' format (config/pgmpc.yaml)")
    parser.add_argument('--start', metavar='ISO', help='first instant of the period '
                        '(ISO 8601 with a UTC offset; default: the file start)')
    parser.add_argument('--end', metavar='ISO', help='end of the period (exclusive; '
                        'default: the file end less one horizon)')
    parser.add_argument('--forecast', default=None, metavar='MODE',
                        help=f'perfect or day-ahead (default: the plant forecast of the '
                             f'params file, else {forecast_default})')


def period_from_args(ns: argparse.Namespace,
                     forecast_default: str) -> Tuple[Period, SiteConfig]:
    """
    Return the period and the site the flags describe.

    Raises
    ------
    ScenarioError
        A bad file, flag or period (one line).

    """
    site = load_site(ns.params_file)
    if ns.forecast is not None:
        site = site.replace(forecast=forecast_mode(ns.forecast))
    elif 'forecast' not in site.sections.get(PLANT_NODE, {}):
        site = site.replace(forecast=forecast_mode(forecast_default))
    start = None if ns.start is None else parse_instant(ns.start, '--start')
    end = None if ns.end is None else parse_instant(ns.end, '--end')
    series = load_price_series(ns.prices, column=ns.price_column, scale=ns.price_scale,
                               dt_s=site.dt_s, fill=ns.fill)
    return market_period(series, site, start, end), site
