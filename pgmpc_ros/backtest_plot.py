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
The backtest figure: monthly savings capture per controller and cumulative savings.

Matplotlib's Agg canvas is used directly (no pyplot, no display), as in
:mod:`pgmpc_ros.plotting`.
"""

from datetime import datetime
from typing import Sequence

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.dates import AutoDateLocator, ConciseDateFormatter
from matplotlib.figure import Figure
import numpy as np

from pgmpc_ros.energy.backtest import BacktestReport
from pgmpc_ros.plotting import CONTROLLER_TITLES

_COLOURS = {'pgmpc': 'tab:green', 'mpc': 'tab:blue', 'policy': 'tab:orange',
            'optimum': 'black'}


def backtest_figure(report: BacktestReport, ends: Sequence[datetime], cost_unit: str,
                    zone_name: str, path) -> None:
    """
    Draw the monthly capture (bars, %) and the cumulative savings against grid only.

    Parameters
    ----------
    report : BacktestReport
        The backtest.
    ends : sequence of datetime.datetime
        The local end instant of each step (the x axis of the savings).
    cost_unit : str
        The unit of costs (``EUR``).
    zone_name : str
        The time zone of the dates, for the axis label.
    path : str or pathlib.Path
        The PNG to write.

    """
    names = list(report.total.controllers)
    fig = Figure(figsize=(8.0, 6.5), layout='constrained')
    FigureCanvasAgg(fig)
    top, bottom = fig.subplots(2, 1)
    months = [m.label for m in report.months]
    width = 0.8 / max(1, len(names))
    x = np.arange(len(months))
    for i, name in enumerate(names):
        values = [100.0 * m.controllers[name].capture for m in report.months]
        total = 100.0 * report.total.controllers[name].capture
        top.bar(x + (i - (len(names) - 1) / 2) * width, values, width,
                color=_COLOURS.get(name), label=f'{CONTROLLER_TITLES.get(name, name)} '
                f'(total {total:.1f} %)')
    top.axhline(100.0, color='black', linewidth=0.8, linestyle='--')
    top.set_xticks(x, months)
    top.set_xlabel('month (local time)')
    top.set_ylabel('savings capture [%]')
    top.set_title('Share of the perfect-foresight savings, per month')
    top.legend(loc='best', fontsize='small')
    grid = np.cumsum(report.grid_only)
    curves = {**report.runs, 'optimum': report.optimum}
    for name in [*names, 'optimum']:
        savings = grid - np.cumsum(curves[name].stage_costs)
        bottom.plot(ends, savings, color=_COLOURS.get(name),
                    label=CONTROLLER_TITLES.get(name, name))
    locator = AutoDateLocator()
    bottom.xaxis.set_major_locator(locator)
    bottom.xaxis.set_major_formatter(ConciseDateFormatter(locator))
    bottom.set_xlabel(f'date ({zone_name})')
    bottom.set_ylabel(f'cumulative savings vs grid only [{cost_unit}]')
    bottom.set_title('Savings against meeting demand from the grid alone')
    bottom.legend(loc='upper left', fontsize='small')
    bottom.grid(True, alpha=0.3)
    fig.savefig(path, dpi=150)
