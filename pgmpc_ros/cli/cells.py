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
Where the cells of a grid run: in this process, a local process pool or a Dask cluster.

``pgmpc_sweep`` and ``pgmpc_tune`` evaluate grids of closed loops, one cell a task. The
engine is chosen here once, by two flags (:func:`add_engine_arguments`): ``--workers W``
(worker processes on this machine, 1: this process) and ``--scheduler ADDRESS`` (the
address of a running ``dask.distributed`` scheduler, say ``tcp://10.0.0.5:8786``; its
workers run the cells and ``--workers`` is not used). Dask is an optional extra
(``pip install pgmpc_ros[dask]``).

A cell is a pure function of its inputs (a deterministic closed loop), its result comes
back pickled, and :meth:`CellEngine.run` returns the results in the order of the cells
whatever order they finish in: a grid gives the same figures, bit for bit, on every engine
(on workers with the same library versions).
"""

from concurrent.futures import as_completed, ProcessPoolExecutor
import multiprocessing
import os
from typing import Any, Callable, List, Optional, Sequence

from pgmpc_ros.energy.errors import ScenarioError
from pgmpc_ros.energy.tuning import in_process

#: Seconds to wait for a Dask scheduler to answer.
CONNECT_TIMEOUT_S = 10.0
#: How to install the optional engine.
DASK_HINT = "pip install 'pgmpc_ros[dask]'"


def add_engine_arguments(parser) -> None:
    """Add ``--workers`` (default: all CPUs) and ``--scheduler ADDRESS`` to a parser."""
    parser.add_argument('--workers', type=int, default=os.cpu_count() or 1,
                        help='worker processes on this machine (default: all CPUs; 1: this '
                             'process)')
    parser.add_argument('--scheduler', metavar='ADDRESS', default=None,
                        help='run the cells on the Dask cluster of this scheduler '
                             f'(tcp://HOST:8786; needs {DASK_HINT}); --workers is then unused')


class _Done:
    """A finished result with the interface of a future (``result()``)."""

    def __init__(self, value):
        self._value = value

    def result(self):
        """Return the value."""
        return self._value


def connect(address: str):
    """
    Return a ``dask.distributed.Client`` of the scheduler at ``address``.

    Raises
    ------
    ScenarioError
        Dask is not installed, the address is malformed or the scheduler does not answer
        within :data:`CONNECT_TIMEOUT_S` (one line).

    """
    try:
        from distributed import Client
        from distributed.comm import parse_address
        from distributed.comm.registry import get_backend
    except ImportError:
        raise ScenarioError(f'--scheduler needs dask.distributed: {DASK_HINT}') from None
    try:
        # A scheme Dask does not know is refused before a client exists: a client whose
        # start failed that way hangs on closing.
        scheme, location = parse_address(address)
        if not location:
            raise ValueError('no host')
        get_backend(scheme)
        return Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except (OSError, ValueError, TypeError) as exc:
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ScenarioError(f'--scheduler {address}: {text}') from None


class CellEngine:
    """
    Run cells in this process, in a local process pool or on a Dask cluster.

    Use it as a context manager: the pool or the client is closed on leaving (the cluster
    itself keeps running).

    Parameters
    ----------
    workers : int
        Worker processes of the local pool (1 or fewer: this process).
    scheduler : str, optional
        Address of a Dask scheduler; when given, its workers run the cells.

    """

    def __init__(self, workers: int = 1, scheduler: Optional[str] = None):
        self.client = connect(scheduler) if scheduler is not None else None
        self.pool = None
        if self.client is None and workers > 1:
            self.pool = ProcessPoolExecutor(
                max_workers=workers, mp_context=multiprocessing.get_context('spawn'))

    def __enter__(self) -> 'CellEngine':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def submit(self, fn: Callable, *args) -> Any:
        """Start ``fn(*args)``; return a handle whose ``result()`` waits for its value."""
        if self.client is not None:
            return self.client.submit(fn, *args, pure=False)
        if self.pool is not None:
            return self.pool.submit(fn, *args)
        return _Done(fn(*args))

    def run(self, fn: Callable, cells: Sequence,
            done: Optional[Callable[[Any], None]] = None) -> List:
        """
        Return ``[fn(cell) for cell in cells]``, the cells run on the engine.

        Parameters
        ----------
        fn : callable
            A module-level function (or a ``functools.partial`` of one): a pool or a
            cluster pickles it.
        cells : sequence
            The cells, each passed as ``fn``'s one argument.
        done : callable, optional
            Called with each result as it finishes (a progress bar).

        Returns
        -------
        list
            The results, in the order of ``cells``.

        """
        if self.client is None and self.pool is None:
            return in_process(fn, cells, done)
        handles = [self.submit(fn, cell) for cell in cells]
        if self.client is not None:
            from distributed import as_completed as dask_completed
            finished = dask_completed(handles, loop=self.client.loop)
        else:
            finished = as_completed(handles)
        for handle in finished:
            if done is not None:
                done(handle.result())
        return [handle.result() for handle in handles]

    def close(self) -> None:
        """Shut the local pool down or close the client."""
        if self.pool is not None:
            self.pool.shutdown(cancel_futures=True)
            self.pool = None
        if self.client is not None:
            self.client.close()
            self.client = None


def run_cells(fn: Callable, cells: Sequence, workers: int = 1,
              scheduler: Optional[str] = None,
              done: Optional[Callable[[Any], None]] = None) -> List:
    """
    Return ``[fn(cell) for cell in cells]`` computed on the engine the flags name.

    Parameters
    ----------
    fn : callable
        A module-level function of one cell (or a ``functools.partial`` of one).
    cells : sequence
        The cells.
    workers : int
        Local worker processes (1: this process); unused with ``scheduler``.
    scheduler : str, optional
        Address of a Dask scheduler.
    done : callable, optional
        Called with each result as it finishes.

    Returns
    -------
    list
        The results in the order of ``cells``.

    """
    with CellEngine(min(workers, max(1, len(cells))), scheduler) as engine:
        return engine.run(fn, cells, done)
