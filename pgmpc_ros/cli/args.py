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
Argument helpers shared by the ``pgmpc_*`` commands.

Every command builds its parser with :func:`make_parser` and adds the flags it shares with
other commands through the ``add_*_argument(s)`` helpers here (``--steps``, ``--horizon``,
``--tau``/``--rho``, ``--prices``, ``--x0``, ``--controllers``, ``--backend``, ``--json``;
``--quiet`` is :func:`pgmpc_ros.cli.progress.add_quiet_argument`), so that a flag means the
same and reads the same everywhere. Every command reports bad input as one line on stderr
and exits with status 2 (:func:`usage_error`); the parsers and the ``parse_*`` and
``check_*`` helpers raise :class:`~pgmpc_ros.energy.scenario.ScenarioError` for it::

    parser = make_parser('pgmpc_compare', __doc__)
    add_prices_argument(parser)
    add_x0_argument(parser)
    try:
        ns = parser.parse_args(args)
        scenario = scenario_from_args(ns)
    except ScenarioError as exc:
        return usage_error('pgmpc_compare', exc)

A site's numbers come from ``--params-file`` (the nodes' parameter file, see
:mod:`pgmpc_ros.energy.site_config`); the flags given on the command line override it, so
the flags of the model, horizon and terminal ingredients default to None here
(:func:`site_from_args` resolves them: the flag, else the file, else the paper's value).
"""

import argparse
from dataclasses import replace
import json
import math
import sys
from typing import List, Optional, Sequence, Type

import numpy as np

from pgmpc_ros.energy.forecast import forecast_mode
from pgmpc_ros.energy.price_profile import default_prices, DEFAULT_X0
from pgmpc_ros.energy.prices import (EPOCH, FILL_MODES, load_price_series, parse_instant,
                                     PriceSeries)
from pgmpc_ros.energy.scenario import (make_terminal, PAPER_HORIZON, PAPER_RHO, PAPER_STEPS,
                                       PAPER_TAU, Scenario, ScenarioError)
from pgmpc_ros.energy.site_config import load_site, PLANT_NODE, site_scenario, SiteConfig
from pgmpc_ros.solvers.factory import BACKENDS

#: Exit status of a command given bad input.
USAGE_STATUS = 2


class OneLineParser(argparse.ArgumentParser):
    """
    An argument parser whose errors raise an exception instead of printing usage and exiting.

    The command catches the exception and prints one line (see :func:`usage_error`), so a
    bad flag gives the same one-line error and exit status 2 as a bad price file.

    Parameters
    ----------
    *args
        Passed to :class:`argparse.ArgumentParser`.
    error_type : type
        Exception raised with argparse's message (default :class:`ScenarioError`).
    **kwargs
        Passed to :class:`argparse.ArgumentParser`.

    """

    def __init__(self, *args, error_type: Type[Exception] = ScenarioError, **kwargs):
        super().__init__(*args, **kwargs)
        self.error_type = error_type

    def error(self, message):
        """Raise :attr:`error_type` with argparse's ``message``."""
        raise self.error_type(message)


def make_parser(prog: str, doc: Optional[str],
                error_type: Type[Exception] = ScenarioError) -> OneLineParser:
    """
    Return a :class:`OneLineParser` for ``prog`` described by the first line of ``doc``.

    Parameters
    ----------
    prog : str
        The command's name (``pgmpc_compare``).
    doc : str or None
        The command module's docstring; its first non-empty line is the description.
    error_type : type
        Exception the parser raises on bad flags.

    Returns
    -------
    OneLineParser
        The parser.

    """
    lines = (doc or '').strip().splitlines()
    return OneLineParser(prog=prog, description=lines[0] if lines else None,
                         error_type=error_type)


def usage_error(prog: str, exc: BaseException, status: int = USAGE_STATUS) -> int:
    """
    Print ``PROG: error: MESSAGE`` (its first line only) on stderr and return ``status``.

    Parameters
    ----------
    prog : str
        The command's name.
    exc : BaseException
        The error; only the first line of its message is printed.
    status : int
        The exit status to return (2: bad input).

    Returns
    -------
    int
        ``status``.

    """
    lines = str(exc).splitlines() or ['']
    print(f'{prog}: error: {lines[0]}', file=sys.stderr)
    return status


def parse_x0(text: Optional[str]) -> np.ndarray:
    """
    Parse ``--x0 X1,X2``.

    Parameters
    ----------
    text : str or None
        Two comma-separated numbers; None gives :data:`DEFAULT_X0`.

    Returns
    -------
    numpy.ndarray
        The initial battery energies ``[x1, x2]`` (bounds are checked by the Scenario).

    Raises
    ------
    ScenarioError
        Not two finite numbers.

    """
    if text is None:
        return np.array(DEFAULT_X0)
    try:
        values = [float(part) for part in text.split(',')]
    except ValueError:
        raise ScenarioError(f'--x0 must be two numbers X1,X2, got {text!r}') from None
    if len(values) != 2 or not all(math.isfinite(v) for v in values):
        raise ScenarioError(f'--x0 must be two finite numbers X1,X2, got {text!r}')
    return np.array(values)


def site_from_args(ns: argparse.Namespace,
                   forecast_default: Optional[str] = None) -> SiteConfig:
    """
    Return the site of ``--params-file`` with the flags given on the command line over it.

    A flag a command does not have, or left at None, keeps the file's value (without a
    file: the code default): ``--horizon``, ``--gamma``, ``--tau``, ``--rho``, ``--x0``,
    ``--forecast``. ``forecast_default``: the forecast mode when neither the flag nor the
    file sets one (None: ``perfect``).

    Raises
    ------
    ScenarioError
        A bad file or flag value (one line).

    """
    site = load_site(getattr(ns, 'params_file', None))
    changes = {}
    if getattr(ns, 'horizon', None) is not None:
        changes['N'] = ns.horizon
    if getattr(ns, 'gamma', None) is not None:
        changes['gamma'] = ns.gamma
    tau, rho = getattr(ns, 'tau', None), getattr(ns, 'rho', None)
    if tau is not None or rho is not None:
        terminal = make_terminal(site.terminal.tau if tau is None else tau,
                                 site.terminal.rho if rho is None else rho)
        changes['terminal'] = replace(terminal, slack_penalty=site.terminal.slack_penalty)
    if getattr(ns, 'x0', None) is not None:
        changes['x0'] = tuple(parse_x0(ns.x0))
    if getattr(ns, 'forecast', None) is not None:
        changes['forecast'] = forecast_mode(ns.forecast)
    elif forecast_default is not None and 'forecast' not in site.sections.get(PLANT_NODE, {}):
        changes['forecast'] = forecast_mode(forecast_default)
    return site.replace(**changes)


def _instant(text: Optional[str], flag: str):
    return None if not text else parse_instant(text, flag)


def series_from_args(ns: argparse.Namespace, site: SiteConfig,
                     period: bool = True) -> PriceSeries:
    """
    Return the prices of ``--prices`` (else the site's ``price_csv``) on the site's steps.

    The ``--price-*``, ``--start``, ``--end`` and ``--fill`` flags override the site's
    ``price_*`` parameters. Without a file: the embedded profile, step 0 at the UNIX epoch.
    ``period=False``: the whole file, ``--start`` and ``--end`` left to the caller (a
    command whose policy needs the prices before the period).

    Raises
    ------
    ScenarioError
        A bad file or flag (``FILE:LINE: reason``).

    """
    flag = getattr(ns, 'prices', None)
    path = flag or site.price_csv or None
    own = flag is not None       # the site's price_* settings belong to its own price_csv
    column = getattr(ns, 'price_column', None) or (None if own else site.price_column or None)
    scale = getattr(ns, 'price_scale', None)
    scale = scale if scale is not None else (1.0 if own else site.price_scale)
    start = _instant(getattr(ns, 'start', None) or (None if own else site.price_start),
                     '--start') if period else None
    end = _instant(getattr(ns, 'end', None) or (None if own else site.price_end),
                   '--end') if period else None
    fill = getattr(ns, 'fill', None) or (None if own else site.price_fill or None)
    if path is None:
        if start is not None or end is not None or column is not None:
            raise ScenarioError('--start, --end and --price-column need --prices FILE')
        return PriceSeries(EPOCH, site.dt_s, default_prices() * scale,
                           source='embedded profile')
    return load_price_series(path, column, scale, site.dt_s, start, end, fill)


def scenario_from_args(ns: argparse.Namespace) -> Scenario:
    """
    Return the scenario the price and site flags describe.

    ``--steps`` left at None: the paper's 1152 on a profile without timestamps (the
    embedded one, or a ``price`` column), the whole period (``--start`` to ``--end``) on a
    timestamped file.

    Raises
    ------
    ScenarioError
        A bad file, flag or combination (one line).

    """
    site = site_from_args(ns)
    series = series_from_args(ns, site)
    if series.filled:
        # stderr: stdout carries only a command's table and JSON line
        print(f'note: {series.source}: --fill hold filled {series.filled} missing '
              'interval(s) with the price before them', file=sys.stderr)
    steps = getattr(ns, 'steps', None)
    if steps is None and series.start == EPOCH:
        steps = PAPER_STEPS
    if steps is not None:
        check_at_least(steps, '--steps')
    return site_scenario(site, series, steps)


def without_demand(scenario: Scenario, path: Optional[str], what: str) -> Scenario:
    """
    Return ``scenario`` when it has no demand column, else raise :class:`ScenarioError`.

    For the commands whose own model or plant keeps the constant demand ``e_ref``: the
    one-line error names the price file ``path`` and the command ``what``.
    """
    if scenario.demand is not None:
        raise ScenarioError(f'{path}: a demand column is not supported by '
                            f'{what} (pgmpc_compare, pgmpc_backtest, pgmpc_tune, '
                            'pgmpc_sweep, pgmpc_demo and the nodes take it)')
    return scenario


def prices_from_arg(path: Optional[str]) -> np.ndarray:
    """
    Return the prices of ``--prices CSV`` on 30-minute steps, or the embedded profile (None).

    Raises
    ------
    ScenarioError
        The file is missing or malformed (see :func:`load_price_series`).

    """
    return default_prices() if path is None else load_price_series(path).prices.copy()


def parse_names(text: str, choices: Sequence[str], flag: str, allow_none: bool = False,
                allow_empty: bool = False) -> List[str]:
    """
    Parse a comma list of names drawn from ``choices``, returned in the order of ``choices``.

    Parameters
    ----------
    text : str
        ``a,b,c`` (blanks around names are ignored).
    choices : sequence of str
        The allowed names, in their canonical order.
    flag : str
        The flag, for the error message (``--controllers``).
    allow_none : bool
        Accept the word ``none`` for an empty list.
    allow_empty : bool
        Accept a list without names.

    Returns
    -------
    list of str
        The named choices, each once, in the order of ``choices``.

    Raises
    ------
    ScenarioError
        An unknown name, or no name when neither ``allow_none`` nor ``allow_empty``.

    """
    if allow_none and text.strip().lower() == 'none':
        return []
    names = [n.strip() for n in text.split(',') if n.strip()]
    unknown = [n for n in names if n not in choices]
    if unknown or not (names or allow_empty):
        alternatives = " or 'none'" if allow_none else ''
        raise ScenarioError(f'{flag} takes a comma list of {", ".join(choices)}'
                            f'{alternatives}, got {text!r}')
    return [n for n in choices if n in names]


def parse_int_list(text: str, flag: str) -> List[int]:
    """
    Parse a comma list of integers ``>= 1`` (``24,48,96``), kept in the order given.

    Parameters
    ----------
    text : str
        The flag's value.
    flag : str
        The flag, for the error message (``--horizons``).

    Returns
    -------
    list of int
        The integers.

    Raises
    ------
    ScenarioError
        Not integers, none, or one below 1.

    """
    try:
        values = [int(v) for v in text.split(',') if v.strip()]
    except ValueError:
        raise ScenarioError(f'{flag} must be a comma list of integers, got {text!r}') from None
    if not values or min(values) < 1:
        raise ScenarioError(f'{flag} must be a comma list of integers >= 1, got {text!r}')
    return values


def check_at_least(value: int, flag: str, low: int = 1) -> int:
    """
    Return ``value`` when it is ``>= low``.

    Raises
    ------
    ScenarioError
        ``FLAG must be >= LOW, got VALUE``.

    """
    if value < low:
        raise ScenarioError(f'{flag} must be >= {low}, got {value}')
    return value


def add_steps_argument(parser, default: Optional[int] = PAPER_STEPS,
                       help_text: str = 'closed-loop steps') -> None:
    """Add ``--steps`` (default: the paper's 1152) to a parser or argument group."""
    parser.add_argument('--steps', type=int, default=default, help=help_text)


def add_horizon_argument(parser) -> None:
    """Add ``--horizon N`` (default: --params-file's, else the paper's 48)."""
    parser.add_argument('--horizon', type=int, default=None,
                        help=f"horizon N (default: --params-file's, else {PAPER_HORIZON})")


def add_terminal_arguments(parser) -> None:
    """Add ``--tau`` and ``--rho``, the terminal ingredients (default: the file's, the paper's)."""
    parser.add_argument('--tau', type=float, default=None,
                        help=f"terminal radius tau (default: --params-file's, else "
                             f'{PAPER_TAU:g})')
    parser.add_argument('--rho', type=float, default=None,
                        help=f"terminal weight rho (default: --params-file's, else "
                             f'{PAPER_RHO:g})')


def add_controllers_argument(parser, choices: Sequence[str]) -> None:
    """Add ``--controllers``: a comma list of ``choices`` (default: all; :func:`parse_names`)."""
    parser.add_argument('--controllers', default=','.join(choices),
                        help='comma list of ' + ', '.join(choices))


def add_prices_argument(parser, required: bool = False) -> None:
    """
    Add the price and site flags to a parser or argument group (``required``: ``--prices``).

    ``--prices CSV`` (default: the params file's ``price_csv``, else the embedded profile),
    ``--price-column NAME``, ``--price-scale S``, ``--start ISO``, ``--end ISO``,
    ``--fill hold``, ``--forecast perfect|day-ahead`` and ``--params-file YAML``; read by
    :func:`scenario_from_args` (or :func:`site_from_args` and :func:`series_from_args`).
    """
    parser.add_argument('--prices', metavar='CSV', required=required,
                        help="price CSV: a 'price' column per step, or a 'timestamp' column "
                             '(ISO 8601 with a UTC offset) and a price column; an optional '
                             "'demand' column (energy per step) replaces e_ref (default: "
                             "--params-file's price_csv, else the embedded profile)")
    parser.add_argument('--price-column', metavar='NAME',
                        help='price column (default: the only numeric one)')
    parser.add_argument('--price-scale', metavar='S', type=float, default=None,
                        help='factor on the prices (0.001: EUR/MWh to EUR/kWh)')
    parser.add_argument('--start', metavar='ISO',
                        help='first instant, ISO 8601 with offset (default: the first row)')
    parser.add_argument('--end', metavar='ISO',
                        help='end instant, ISO 8601 with offset (default: the end of the '
                             'last row)')
    parser.add_argument('--fill', choices=FILL_MODES,
                        help='hold: fill gaps by holding the last price (default: a gap is '
                             'an error)')
    parser.add_argument('--forecast', metavar='MODE',
                        help='what the controllers plan on: perfect or day-ahead (the prices '
                             "published by 13:00 local time; default: --params-file's, "
                             'else perfect)')
    parser.add_argument('--params-file', metavar='YAML',
                        help="the site's parameters in the nodes' format (ros__parameters "
                             'of config/pgmpc.yaml); flags override them')


def add_x0_argument(parser) -> None:
    """Add ``--x0 X1,X2`` (see :func:`parse_x0`) to a parser or argument group."""
    parser.add_argument('--x0', metavar='X1,X2', help='initial battery energies')


def add_backend_argument(parser, what: str = '') -> None:
    """
    Add ``--backend`` (one of the solver backends, default ``production``).

    Parameters
    ----------
    parser : argparse.ArgumentParser or argument group
        Where to add the flag.
    what : str
        What the backend is for, inserted in the help (``for pgmpc and mpc``).

    """
    parser.add_argument('--backend', default='production', choices=BACKENDS,
                        help='solver backend' + (f' {what}' if what else '')
                             + ' (default: production)')


def add_json_argument(parser, help_text: str = 'end with one JSON line of the results') -> None:
    """Add ``--json``: the command's last stdout line is one JSON object."""
    parser.add_argument('--json', action='store_true', help=help_text)


def _plain(value):
    """Return ``value`` with numpy types as Python ones and non-finite floats as None."""
    if isinstance(value, dict):     # keys as json.dumps writes them (None -> "null")
        return {k if isinstance(k, str) else json.dumps(_plain(k)): _plain(v)
                for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def json_line(obj) -> str:
    """
    Return ``obj`` as one line of strict JSON, the ``--json`` output of every command.

    ``json.dumps`` writes NaN and Infinity, which JSON does not have and strict parsers
    refuse: a value that is not a finite number (a percentage of a zero cost, a solve time
    that was never taken) becomes ``null``; numpy scalars and arrays become numbers and
    lists.
    """
    return json.dumps(_plain(obj), allow_nan=False, default=float)
