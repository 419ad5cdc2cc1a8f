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
``pgmpc_tune``: choose the guide policy, tau and rho by closed-loop cost on a price history.

Example::

    pgmpc_tune --prices history.csv --price-scale 0.001 --forecast day-ahead \
        --start 2022-01-01T00:00:00+01:00 --end 2023-01-01T00:00:00+01:00 -o tuned.yaml

Stages (:mod:`pgmpc_ros.energy.tuning`): the trailing-quantile policy's window and
quantile, then ``tau`` at the site's ``rho``, then ``rho``. The cells of a stage run in a
process pool (``--workers``) or on a Dask cluster (``--scheduler ADDRESS``, the same file
either way; :mod:`pgmpc_ros.cli.cells`), with a progress bar on stderr when it is a
terminal (``--quiet``: none). The output is a complete parameter file in the nodes'
format (the base ``--params-file``, else the shipped ``config/pgmpc.yaml``, with the tuned
values), its comment header recording the period and the chosen figures; the same history
gives the same file. Bad input is one line on stderr and exit status 2.
"""

import argparse
from pathlib import Path
import sys
from typing import List, Optional

from pgmpc_ros.cli.args import check_at_least, make_parser, usage_error
from pgmpc_ros.cli.cells import add_engine_arguments, CellEngine
from pgmpc_ros.cli.market import add_market_arguments, period_from_args
from pgmpc_ros.cli.progress import add_quiet_argument, progress_bar
from pgmpc_ros.energy.backtest import Period
from pgmpc_ros.energy.errors import ScenarioError
from pgmpc_ros.energy.forecast import time_zone
from pgmpc_ros.energy.shipped import config_file
from pgmpc_ros.energy.tuning import (QUANTILES, RHO_FACTORS, rho_grid, TAUS, tune,
                                     tuned_sections, TuneResult, WINDOWS)

PROG = 'pgmpc_tune'


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``pgmpc_tune``."""
    parser = make_parser(PROG, __doc__)
    add_market_arguments(parser)
    parser.add_argument('-o', '--output', metavar='TUNED.yaml', required=True,
                        help="parameter file to write (the nodes' format)")
    add_engine_arguments(parser)
    add_quiet_argument(parser)
    return parser


def read_yaml(path: Path) -> dict:
    """Return the raw node mapping of a parameter file."""
    import yaml
    data = yaml.safe_load(path.read_text(encoding='utf-8'))
    if not isinstance(data, dict) or not all(
            isinstance(body, dict) and isinstance(body.get('ros__parameters'), dict)
            for body in data.values()):
        raise ScenarioError(f'{path}: not a parameter file (node names to ros__parameters)')
    return data


def _node(key) -> str:
    return str(key).rstrip('/').split('/')[-1]


def complete_file(base: Optional[dict], tuned: dict) -> dict:
    """
    Return the output file: the shipped defaults, the base file over them, the tuned values.

    Each node of the shipped ``config/pgmpc.yaml`` keeps the base file's key for it (a
    namespace such as ``/site_001/pgmpc_node``), else ``/**/<node>``; a parameter that the
    base sets for every node (``/**``) is not repeated from the defaults, so it still holds.
    """
    shipped = read_yaml(config_file('pgmpc.yaml'))
    base = base or {}
    out = {key: {'ros__parameters': dict(body['ros__parameters'])}
           for key, body in base.items()}
    common = {name for key, body in base.items() if _node(key) in ('**', '*')
              for name in body['ros__parameters']}
    for key, body in shipped.items():
        node = _node(key)
        defaults = {k: v for k, v in body['ros__parameters'].items() if k not in common}
        keys = [k for k in out if _node(k) == node] or [f'/**/{node}']
        for target in keys:
            own = out.get(target, {'ros__parameters': {}})['ros__parameters']
            out[target] = {'ros__parameters': {**defaults, **own}}
    for node, values in tuned.items():
        for target in [k for k in out if _node(k) == node]:
            out[target]['ros__parameters'].update(values)
    return out


def header(ns: argparse.Namespace, period: Period, result: TuneResult) -> List[str]:
    """Return the comment lines that record the history and the chosen figures."""
    s = period.scenario
    g = result.guide
    zone = time_zone(s.tz)
    scale = 1.0 if ns.price_scale is None else ns.price_scale
    first, end = (s.series.instant(k).astimezone(zone).isoformat() for k in (0, s.steps))
    return [
        f'# Tuned by pgmpc_tune on {Path(ns.prices).name} (price scale {scale:g}, '
        f'forecast {s.forecast}).',
        f'# History: {first} to {end} '
        f'({s.steps} steps of {s.params.dt * 3600.0:g} s).',
        f'# Guide policy: {g.mode}, p_bar_window {g.window} steps, p_bar_quantile '
        f'{g.quantile:g}; tau {result.tau:g}, rho {result.rho:g}.',
        f'# PG-MPC on the history: cost {result.cost:.2f}, grid only {result.grid_only:.2f}, '
        f'optimum {result.optimum:.2f}, capture {100.0 * result.capture:.1f} %.',
        '# Start the nodes with: --ros-args --params-file THIS_FILE',
        '',
    ]


def write_tuned(ns: argparse.Namespace, base: Optional[dict], period: Period,
                result: TuneResult) -> str:
    """Write the complete tuned parameter file and return its text."""
    import yaml
    s = period.scenario
    merged = complete_file(base, tuned_sections(result, s.forecast, s.demand is not None))
    text = '\n'.join(header(ns, period, result)) + yaml.safe_dump(
        merged, sort_keys=False, default_flow_style=False)
    Path(ns.output).write_text(text, encoding='utf-8')
    return text


def print_cells(result: TuneResult) -> None:
    """Print every cell's total cost, stage by stage."""
    print(f'{"controller":<10} {"p_bar_window":>12} {"p_bar_quantile":>14} {"tau":>8} '
          f'{"rho":>8} {"cost":>12} {"max_violation":>13}')
    for r in result.cells:
        c = r.cell
        print(f'{c.controller:<10} {c.guide.window:>12d} {c.guide.quantile:>14.3g} '
              f'{c.tau:>8g} {c.rho:>8.3g} {r.cost:>12.2f} {r.max_violation:>13.1e}')


def main(args=None) -> int:
    """Run ``pgmpc_tune``; return the exit status."""
    try:
        ns = build_parser().parse_args(args)
        period, _site = period_from_args(ns, 'day-ahead')
        base = None if ns.params_file is None else read_yaml(Path(ns.params_file))
        check_at_least(ns.workers, '--workers')
        engine = CellEngine(ns.workers, ns.scheduler)
    except (ScenarioError, ValueError, OSError) as exc:
        return usage_error(PROG, exc)
    rhos = set(rho_grid(period.prices, RHO_FACTORS)) - {period.scenario.terminal.rho}
    cells = len(WINDOWS) * len(QUANTILES) + len(TAUS) + len(rhos)
    with progress_bar(cells, 'tune', quiet=ns.quiet, unit='cell') as bar, engine:
        result = tune(period, engine.run, done=lambda _r: bar.update(1))
    print_cells(result)
    try:
        write_tuned(ns, base, period, result)
    except OSError as exc:
        return usage_error(PROG, exc)
    g = result.guide
    print(f'chosen: {g.mode} p_bar_window={g.window} p_bar_quantile={g.quantile:g} '
          f'tau={result.tau:g} rho={result.rho:g}; PG-MPC capture on the history '
          f'{100.0 * result.capture:.1f} % -> {ns.output}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
