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
The one progress bar every long command uses (tqdm on stderr).

A bar is shown only when its stream (stderr by default) is a terminal and ``--quiet`` was
not given, so logs, pipes and CI stay clean. Typical use::

    parser = argparse.ArgumentParser()
    add_quiet_argument(parser)
    ns = parser.parse_args(args)
    with progress_bar(scenario.steps, 'pgmpc', quiet=ns.quiet) as bar:
        run('pgmpc', scenario, progress=step_hook(bar))
"""

import argparse
import os
import sys
from typing import Callable, Dict, Iterable, Optional, Sequence, TextIO

from tqdm import tqdm


def add_quiet_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``-q/--quiet`` (no progress bars) to a command's parser."""
    parser.add_argument('-q', '--quiet', action='store_true',
                        help='no progress bars (they are also off when stderr is not a terminal)')


def progress_enabled(quiet: bool = False, stream: Optional[TextIO] = None) -> bool:
    """
    Return whether a bar should be drawn: not ``quiet`` and ``stream`` is a terminal.

    Parameters
    ----------
    quiet : bool
        The command's ``--quiet`` flag.
    stream : file-like, optional
        Where the bar would go; ``sys.stderr`` by default.

    Returns
    -------
    bool
        True when a bar is shown.

    """
    if quiet:
        return False
    stream = sys.stderr if stream is None else stream
    isatty = getattr(stream, 'isatty', None)
    try:
        return bool(isatty and isatty())
    except (OSError, ValueError):
        return False


def progress_bar(total: Optional[int], desc: str = '', quiet: bool = False,
                 unit: str = 'step', stream: Optional[TextIO] = None,
                 position: Optional[int] = None) -> tqdm:
    """
    Return a tqdm bar on ``stream`` (stderr), disabled when :func:`progress_enabled` is False.

    A disabled bar accepts every call (``update``, ``set_postfix``, ``close``, ``with``) and
    writes nothing, so callers never branch on quietness.

    Parameters
    ----------
    total : int or None
        Number of units of work (None when unknown).
    desc : str
        Label in front of the bar.
    quiet : bool
        The command's ``--quiet`` flag.
    unit : str
        Name of one unit (``step``, ``run``, ``cell``).
    stream : file-like, optional
        Where the bar goes; ``sys.stderr`` by default.
    position : int, optional
        Line offset for several bars at once (tqdm's ``position``).

    Returns
    -------
    tqdm.tqdm
        The bar; use it as a context manager or call ``close()``.

    """
    stream = sys.stderr if stream is None else stream
    # A pty without a size (0 x 0) would make tqdm draw nothing: assume 80 x 20 there.
    sized = min(_terminal_size(stream)) > 0
    return tqdm(total=total, desc=desc, unit=unit, file=stream, position=position,
                disable=not progress_enabled(quiet, stream), dynamic_ncols=sized,
                ncols=None if sized else 80, nrows=None if sized else 20, leave=True,
                mininterval=0.2)


def _terminal_size(stream) -> tuple:
    """Return ``(columns, lines)`` of the terminal behind ``stream`` (0s when unknown)."""
    try:
        return tuple(os.get_terminal_size(stream.fileno()))
    except (AttributeError, OSError, ValueError):
        return 0, 0


def step_hook(bar: tqdm) -> Callable[[int], None]:
    """Return a ``progress(k)`` hook for ``closed_loop.simulate``/``runs.run``: one tick a step."""
    def hook(_k: int) -> None:
        bar.update(1)
    return hook


def core_runs(names: Sequence[str], scenario, backend: str = 'production',
              quiet: bool = False, desc: str = 'runs') -> Dict[str, object]:
    """
    Run the named core controllers on ``scenario`` under one bar over all closed-loop steps.

    Parameters
    ----------
    names : sequence of str
        Controllers of :data:`pgmpc_ros.energy.runs.CONTROLLERS`; ``optimum`` (one open-loop
        solve) adds no steps to the bar.
    scenario : pgmpc_ros.energy.scenario.Scenario
        The scenario.
    backend : str
        Solver backend.
    quiet : bool
        The command's ``--quiet`` flag.
    desc : str
        Label in front of the bar.

    Returns
    -------
    dict
        Name -> ``ClosedLoopResult``, in the order of ``names``.

    """
    from pgmpc_ros.energy.runs import run
    closed_loop = [name for name in names if name != 'optimum']
    results = {}
    with progress_bar(len(closed_loop) * scenario.steps, desc, quiet=quiet) as bar:
        for name in names:
            bar.set_postfix_str(name)
            results[name] = run(name, scenario, backend,
                                progress=None if name == 'optimum' else step_hook(bar))
    return results


def track(iterable: Iterable, total: Optional[int] = None, desc: str = '',
          quiet: bool = False, unit: str = 'run', stream: Optional[TextIO] = None):
    """Yield from ``iterable`` while a bar counts the items (see :func:`progress_bar`)."""
    if total is None and hasattr(iterable, '__len__'):
        total = len(iterable)
    with progress_bar(total, desc, quiet=quiet, unit=unit, stream=stream) as bar:
        for item in iterable:
            yield item
            bar.update(1)
