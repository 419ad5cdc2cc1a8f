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
and calls ``problem.solve(method='CPG')``, the generated solve method, timed by wall
clock as (c) is. A fresh production solver replays the same calls by turns with it, so the
ratio pairs runs made milliseconds apart. The row is skipped, with its reason, in the
quick configuration, without cvxpygen or a C compiler, or when generation fails.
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

from pgmpc_ros.cli.bench.stats import p50_ms, percentiles, rel_diff
from pgmpc_ros.solvers.cvxpy_solver import CvxpySolver, discounted_weights
from pgmpc_ros.solvers.factory import make_solver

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


def _by_turns(scenario, calls: list, ref: CvxpySolver, scale: float) -> dict:
    """Time the generated solve and a fresh production solver by turns on ``calls``."""
    production = make_solver(scenario.ocp, scenario.terminal, 'production')
    idx = list(scenario.ocp.terminal_idx)
    a_s, g_s, diffs, failed = [], [], [], 0
    for x, w, x_f, warm_u, plan in calls:
        a_s.append(production.solve(x, w, x_f, warm_u).solve_s)
        ref._x0.value = np.asarray(x, dtype=float)
        ref._q.value = discounted_weights(scenario.ocp, w)
        ref._x_f.value = np.asarray(x_f, dtype=float)[idx]
        start = time.perf_counter()
        ref._problem.solve(method='CPG')
        g_s.append(time.perf_counter() - start)
        status = str(ref._problem.status).split(' ', 1)[0]
        if status in _OK and ref._problem.value is not None:
            diffs.append(rel_diff(plan.objective, float(ref._problem.value), scale))
        else:
            failed += 1
    return {**percentiles(g_s), 'a_p50_ms': p50_ms(a_s), 'ratio': p50_ms(g_s) / p50_ms(a_s),
            'objective_rel_diff': max(diffs) if diffs else float('nan'), 'failed': failed}


def codegen_row(scenario, calls: list, scale: float, quick: bool,
                tick: Callable[[str], None] = lambda text: None) -> dict:
    """
    Return the CVXPYgen row on the solve calls of a PG-MPC loop, or why it was skipped.

    Parameters
    ----------
    scenario : Scenario
        The scenario of the loop (its ``ocp`` and ``terminal``).
    calls : list of tuple
        The loop's solve calls ``(x, w, x_f, warm_u, plan)`` that succeeded.
    scale : float
        The magnitude of an optimum (for the relative objective difference).
    quick : bool
        The quick configuration: skipped (the compilation alone outlasts it).
    tick : callable
        Called once at the end.

    Returns
    -------
    dict
        ``skipped`` (the reason), or the percentiles of the generated solve with
        ``a_p50_ms`` (the production replay timed by turns), ``ratio`` (generated over
        production p50), ``objective_rel_diff``, ``failed``, ``solver`` and ``build_s``.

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
        row = _by_turns(scenario, calls, ref, scale)
    tick('CVXPYgen')
    return {**row, 'solver': CODEGEN_SOLVER, 'build_s': build_s}
