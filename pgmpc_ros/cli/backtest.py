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

r"""
``pgmpc_backtest``: the controllers on a market's history, per calendar month and in total.

Example::

    pgmpc_backtest --prices prices.csv --price-scale 0.001 --params-file tuned.yaml \
        --start 2023-01-01T00:00:00+01:00 --end 2023-07-01T00:00:00+02:00 --plot bt.png

One continuous closed loop per controller over the whole period (the batteries carry over
from month to month), planning on the forecast (``--forecast``, default the plant's in the
params file, else ``day-ahead``) and paying the realised prices; grid only (no battery use)
and the perfect-foresight optimum of the whole period (one program, the production solver)
are the references. Per month (local time) and in total: cost, savings against grid only,
capture ``(grid_only - cost) / (grid_only - optimum)`` and the largest constraint
violation. ``--json`` ends stdout with one line
``{"months": [{"month": .., "grid_only": .., "optimum": .., "pgmpc": {"cost": ..,
"capture": .., "max_violation": ..}, ..}, ..], "total": {..}}``. A progress bar goes to
stderr when it is a terminal (``--quiet``: none). Bad input is one line on stderr and exit
status 2.
"""

import argparse
from datetime import timedelta
import sys
import time
from typing import List

from pgmpc_ros.cli.args import (add_json_argument, json_line, make_parser, parse_names,
                                usage_error)
from pgmpc_ros.cli.market import add_market_arguments, period_from_args
from pgmpc_ros.cli.progress import add_quiet_argument, progress_bar, step_hook
from pgmpc_ros.energy.backtest import (backtest, BACKTEST_CONTROLLERS, BacktestReport,
                                       PeriodFigures, report_json)
from pgmpc_ros.energy.errors import ScenarioError
from pgmpc_ros.energy.forecast import time_zone

PROG = 'pgmpc_backtest'
TITLES = {'pgmpc': 'PG-MPC', 'mpc': 'MPC', 'policy': 'policy'}


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``pgmpc_backtest``."""
    parser = make_parser(PROG, __doc__)
    add_market_arguments(parser, 'day-ahead')
    parser.add_argument('--controllers', default=','.join(BACKTEST_CONTROLLERS),
                        help='comma list of ' + ', '.join(BACKTEST_CONTROLLERS))
    add_json_argument(parser)
    parser.add_argument('--plot', metavar='OUT.png',
                        help='monthly capture and cumulative savings as a figure')
    add_quiet_argument(parser)
    return parser


def table_lines(report: BacktestReport) -> List[str]:
    """Return the monthly table: costs, savings capture and the largest violation."""
    names = list(report.total.controllers)
    head = f'{"month":<8} {"grid only":>11} {"optimum":>11}'
    for name in names:
        head += f' {TITLES[name] + " cost":>13} {"capture":>8}'
    lines = [head + f' {"max viol.":>9}']

    def row(figures: PeriodFigures) -> str:
        text = f'{figures.label:<8} {figures.grid_only:>11.2f} {figures.optimum:>11.2f}'
        for name in names:
            f = figures.controllers[name]
            text += f' {f.cost:>13.2f} {100.0 * f.capture:>7.1f}%'
        worst = max(f.max_violation for f in figures.controllers.values())
        return text + f' {worst:>9.1e}'
    lines += [row(m) for m in report.months]
    lines.append(row(report.total))
    return lines


def cost_unit(source: str, scale: float) -> str:
    """Return the unit of costs: EUR for a ``..eur_per_mwh`` column at scale 0.001."""
    if scale == 0.001 and 'eur_per_mwh' in source.lower():
        return 'EUR'
    return 'price x energy'


def main(args=None) -> int:
    """Run ``pgmpc_backtest``; return the exit status."""
    try:
        ns = build_parser().parse_args(args)
        names = parse_names(ns.controllers, BACKTEST_CONTROLLERS, '--controllers')
        period, _site = period_from_args(ns, 'day-ahead')
    except (ScenarioError, ValueError, OSError) as exc:
        return usage_error(PROG, exc)
    s = period.scenario
    start = time.perf_counter()
    with progress_bar(len(names) * s.steps, 'backtest', quiet=ns.quiet) as bar:
        report = backtest(period, names, progress=step_hook(bar))
    wall = time.perf_counter() - start
    zone = time_zone(s.tz)
    unit = cost_unit(period.source, ns.price_scale)
    print(f'{s.steps} steps of {s.params.dt * 3600.0:g} s from '
          f'{s.start.astimezone(zone).isoformat()} to '
          f'{s.series.instant(s.steps).astimezone(zone).isoformat()}, forecast {s.forecast}, '
          f'guide {period.guide.mode}; costs in {unit}')
    print('\n'.join(table_lines(report)))
    print(f'{s.steps} steps x {len(names)} controllers and the optimum in {wall:.1f} s '
          f'(optimum {report.optimum.wall_s:.1f} s)')
    if ns.plot:
        from pgmpc_ros.backtest_plot import backtest_figure
        ends = [(s.start + timedelta(seconds=(k + 1) * s.params.dt * 3600.0)).astimezone(zone)
                for k in range(s.steps)]
        backtest_figure(report, ends, unit, s.tz, ns.plot)
    if ns.json:
        print(json_line(report_json(report)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
