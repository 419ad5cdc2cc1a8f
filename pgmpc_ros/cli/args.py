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
        scenario = Scenario(prices=prices_from_arg(ns.prices), x0=parse_x0(ns.x0))
    except ScenarioError as exc:
        return usage_error('pgmpc_compare', exc)
"""

import argparse
import json
import math
import sys
from typing import List, Optional, Sequence, Type

import numpy as np

from pgmpc_ros.energy.price_profile import default_prices, DEFAULT_X0
from pgmpc_ros.energy.prices import load_prices
from pgmpc_ros.energy.scenario import (PAPER_HORIZON, PAPER_RHO, PAPER_STEPS, PAPER_TAU,
                                       ScenarioError)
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


def prices_from_arg(path: Optional[str]) -> np.ndarray:
    """
    Return the prices of ``--prices CSV``, or the embedded default profile when None.

    Parameters
    ----------
    path : str or None
        A CSV with a header ``price``.

    Returns
    -------
    numpy.ndarray
        ``p(k)``.

    Raises
    ------
    ScenarioError
        The file is missing or malformed (see :func:`pgmpc_ros.energy.scenario.load_prices`).

    """
    return default_prices() if path is None else load_prices(path)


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
    """Add ``--horizon N`` (default: the paper's 48) to a parser or argument group."""
    parser.add_argument('--horizon', type=int, default=PAPER_HORIZON, help='horizon N')


def add_terminal_arguments(parser) -> None:
    """Add ``--tau`` and ``--rho``, the terminal ingredients (default: the paper's)."""
    parser.add_argument('--tau', type=float, default=PAPER_TAU, help='terminal radius tau')
    parser.add_argument('--rho', type=float, default=PAPER_RHO, help='terminal weight rho')


def add_controllers_argument(parser, choices: Sequence[str]) -> None:
    """Add ``--controllers``: a comma list of ``choices`` (default: all; :func:`parse_names`)."""
    parser.add_argument('--controllers', default=','.join(choices),
                        help='comma list of ' + ', '.join(choices))


def add_prices_argument(parser) -> None:
    """Add ``--prices CSV`` (default: the embedded profile) to a parser or argument group."""
    parser.add_argument('--prices', metavar='CSV',
                        help='price CSV with a header "price" (default: the embedded profile)')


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
