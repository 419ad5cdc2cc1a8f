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
The period of ``pgmpc_tune`` and ``pgmpc_backtest``: a price history and a site.

The flags are the market flags of every command (:func:`pgmpc_ros.cli.args.add_prices_argument`,
``--prices`` required). The whole file is read, so that the prices before ``--start`` are
the guide policy's record; ``--start`` and ``--end`` then cut the
:class:`~pgmpc_ros.energy.backtest.Period`.
"""

import argparse
from typing import Tuple

from pgmpc_ros.cli.args import add_prices_argument, series_from_args, site_from_args
from pgmpc_ros.energy.backtest import market_period, Period
from pgmpc_ros.energy.prices import parse_instant
from pgmpc_ros.energy.site_config import SiteConfig


def add_market_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the price, site and period flags (``--prices`` required) to ``parser``."""
    add_prices_argument(parser, required=True)


def period_from_args(ns: argparse.Namespace,
                     forecast_default: str) -> Tuple[Period, SiteConfig]:
    """
    Return the period and the site the flags describe.

    Raises
    ------
    ScenarioError
        A bad file, flag or period (one line).

    """
    site = site_from_args(ns, forecast_default)
    series = series_from_args(ns, site, period=False)
    start = None if not ns.start else parse_instant(ns.start, '--start')
    end = None if not ns.end else parse_instant(ns.end, '--end')
    return market_period(series, site, start, end), site
