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
The CVXPYgen row: C code generated for the cvxpy DPP problem, against the production path.

CVXPYgen (an optional package, ``pip install cvxpygen``; it needs a C compiler) writes and
compiles a C solver for the exact problem of path (c), the
:class:`~pgmpc_ros.solvers.cvxpy_solver.CvxpySolver`'s DPP problem, with the conic solver
:data:`CODEGEN_SOLVER`. The code is generated into a temporary directory at bench time (one
to two minutes of compilation) and imported from there; each step sets the parameters
and calls ``problem.solve(method='CPG')``, the generated solve method. It is timed as (a)
and (c) are (:mod:`~pgmpc_ros.cli.bench.passes`): passes over the loop's problems by
turns with passes of a fresh production solver replaying the loop's calls, so that the
ratio pairs runs made seconds apart, after the compilation. The row is skipped, with its
reason, in the quick configuration, without cvxpygen or a C compiler, or when generation
fails.
"""

import contextlib
import importlib
import io
import os
import shutil
import sys
import tempfile
import time
from typing import Callable, Optional

import numpy as np

from pgmpc_ros.cli.bench.passes import pass_row, PASSES, production_pass, timed_pass
from pgmpc_ros.cli.bench.stats import rel_diff
from pgmpc_ros.solvers.cvxpy_solver import CvxpySolver, discounted_weights

#: The conic solver CVXPYgen generates code for (ECOS: second-order cones, no Rust needed).
CODEGEN_SOLVER = 'ECOS'
#: Statuses of a solved problem: CVXPYgen's ECOS method reports ECOS's exit flag as text
#: (0: optimal, 10: optimal to reduced accuracy), other solvers cvxpy's words.
_OK = ('0', '10', 'optimal', 'optimal_inaccurate')


def unavailable() -> Optional[str]:
    """Return why the CVXPYgen row cannot run here, or None when it can."""
    try:
        import cvxpygen  # noqa: F401
    except ImportError:
        return 'cvxpygen not installed (pip install cvxpygen)'
    if not any(shutil.which(cc) for cc in ('cc', 'gcc', 'clang')):
        return 'no C compiler (cc) on PATH'
    return None


def _module_name() -> str:
    """Return the package name of the generated code (one per process)."""
    return f'pgmpc_bench_cpg_{os.getpid()}'


@contextlib.contextmanager
def _importable(workdir: str):
    """Put ``workdir`` on ``sys.path`` for the block; forget the modules loaded from it."""
    sys.path.insert(0, workdir)
    try:
        yield
    finally:
        sys.path.remove(workdir)
        for module in [m for m in sys.modules if m.startswith(_module_name())]:
            del sys.modules[module]


def generate(problem, workdir: str) -> Callable:
    """Generate, compile and import the C solver of ``problem`` in ``workdir``; return it."""
    from cvxpygen import cpg
    cwd = os.getcwd()
    try:
        os.chdir(workdir)       # CVXPYgen imports the code directory by its relative name
        with contextlib.redirect_stdout(io.StringIO()):
            cpg.generate_code(problem, code_dir=_module_name(), solver=CODEGEN_SOLVER,
                              wrapper=True, prefix='pgmpc')
    finally:
        os.chdir(cwd)
    return importlib.import_module(f'{_module_name()}.cpg_solver').cpg_solve


def _generated_solve(scenario, ref: CvxpySolver) -> Callable:
    """Return the generated solve as ``solve(x, w, x_f, warm_u) -> objective or None``."""
    idx = scenario.ocp.terminal_index

    def solve(x, w, x_f, warm_u):
        ref._x0.value = np.asarray(x, dtype=float)
        ref._q.value = discounted_weights(scenario.ocp, w)
        ref._x_f.value = np.asarray(x_f, dtype=float)[idx]
        ref._problem.solve(method='CPG')
        status = str(ref._problem.status).split(' ', 1)[0]
        value = ref._problem.value
        return float(value) if status in _OK and value is not None else None
    return solve


def _in_passes(scenario, calls: list, ref: CvxpySolver, scale: float) -> dict:
    """Time the generated solve and a fresh production solver in passes by turns."""
    solve = _generated_solve(scenario, ref)
    solved = [call for call in calls if call[4].ok]
    a_passes, g_passes = [], []
    for _ in range(PASSES):
        a_passes.append(production_pass(scenario, calls))
        g_passes.append(timed_pass(solve, solved))
    values = [(call[4].objective, value) for done in g_passes
              for call, value in zip(solved, done['results'])]
    diffs = [rel_diff(planned, value, scale) for planned, value in values if value is not None]
    row, a_row = pass_row(g_passes), pass_row(a_passes)
    return {**row, 'a_p50_ms': a_row['p50_ms'], 'ratio': row['p50_ms'] / a_row['p50_ms'],
            'objective_rel_diff': max(diffs) if diffs else float('nan'),
            'failed': sum(value is None for value in g_passes[0]['results'])}


def codegen_row(scenario, calls: list, scale: float, quick: bool,
                tick: Callable[[str], None] = lambda text: None) -> dict:
    """
    Return the CVXPYgen row on the solve calls of a PG-MPC loop, or why it was skipped.

    Parameters
    ----------
    scenario : Scenario
        The scenario of the loop (its ``ocp`` and ``terminal``).
    calls : list of tuple
        The loop's solve calls ``(x, w, x_f, warm_u, plan)``, failed ones too (the
        production passes replay them all; the generated code solves those that
        succeeded).
    scale : float
        The magnitude of an optimum (for the relative objective difference).
    quick : bool
        The quick configuration: skipped (the compilation alone outlasts it).
    tick : callable
        Called once at the end.

    Returns
    -------
    dict
        ``skipped`` (the reason), or the row of the generated solve
        (:func:`~pgmpc_ros.cli.bench.passes.pass_row`) with ``a_p50_ms`` (its own passes of
        the production replay), ``ratio`` (generated over production p50),
        ``objective_rel_diff``, ``failed`` (solves of one pass not optimal), ``solver`` and
        ``build_s``.

    """
    reason = '--quick (generating and compiling the C code takes a minute or two)' \
        if quick else unavailable()
    if reason is not None:
        tick('CVXPYgen skipped')
        return {'skipped': reason}
    ref = CvxpySolver(scenario.ocp, scenario.terminal)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix='pgmpc_cpg_') as workdir, _importable(workdir):
        try:
            cpg_solve = generate(ref._problem, workdir)
        except Exception as exc:    # a third-party build: any failure skips the row
            tick('CVXPYgen failed')
            text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            return {'skipped': f'code generation failed: {text}'}
        build_s = time.perf_counter() - start
        ref._problem.register_solve('CPG', cpg_solve)
        row = _in_passes(scenario, calls, ref, scale)
    tick('CVXPYgen')
    return {**row, 'solver': CODEGEN_SOLVER, 'build_s': build_s}
