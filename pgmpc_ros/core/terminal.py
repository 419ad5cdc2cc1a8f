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
PG-MPC terminal ingredients (paper, section II-C).

The terminal cost :func:`V_f`, the terminal region :func:`X_f` and the policy
approximation error :func:`d`:

.. math::

    V_f(x, x_f) = \rho \, |x - x_f|, \qquad
    X_f(x_f) = \{x \in X : |x - x_f| \le \tau\}, \qquad
    d = \max\{0, (L - \rho) \tau\}.

The norm is Euclidean over the state components ``EconomicOCP.terminal_idx`` (the time
components of ``x`` and ``x_f`` coincide).
"""

import math

import numpy as np

from pgmpc_ros.core.problem import EconomicOCP, state_violation, TerminalIngredients


def terminal_distance(ocp: EconomicOCP, x: np.ndarray, x_f: np.ndarray) -> float:
    """
    Return ``|x - x_f|``, the Euclidean norm over ``ocp.terminal_idx``.

    ``sqrt(d . d)`` of the difference ``d``, as ``numpy.linalg.norm`` takes it, without
    its dispatch (the controller takes this norm at every step).
    """
    idx = ocp.terminal_index
    d = np.asarray(x, float)[idx] - np.asarray(x_f, float)[idx]
    return math.sqrt(d.dot(d))


def V_f(ocp: EconomicOCP, terminal: TerminalIngredients, x: np.ndarray,
        x_f: np.ndarray) -> float:
    r"""
    Return the terminal cost of ``x`` for the centre ``x_f``.

    .. math::

        V_f(x, x_f) := \rho \, |x - x_f|

    Parameters
    ----------
    ocp : EconomicOCP
        Gives the components the norm runs over.
    terminal : TerminalIngredients
        Gives ``rho``.
    x, x_f : numpy.ndarray
        Terminal state and terminal-region centre.

    Returns
    -------
    float
        The terminal cost.

    """
    return terminal.rho * terminal_distance(ocp, x, x_f)


def X_f(ocp: EconomicOCP, terminal: TerminalIngredients, x: np.ndarray, x_f: np.ndarray,
        tol: float = 1e-6) -> bool:
    r"""
    Return whether ``x`` lies in the terminal region of the centre ``x_f``.

    .. math::

        X_f(x_f) := \{x \in X : |x - x_f| \le \tau\}

    Parameters
    ----------
    ocp : EconomicOCP
        Gives ``X`` and the norm's components.
    terminal : TerminalIngredients
        Gives ``tau``.
    x, x_f : numpy.ndarray
        The state to test and the centre.
    tol : float
        Allowance for solver round-off, on the distance and on the bounds.

    Returns
    -------
    bool
        True when ``x`` is in the terminal region.

    """
    return (terminal_distance(ocp, x, x_f) <= terminal.tau + tol
            and state_violation(ocp, x) <= tol)


def d(L: float, terminal: TerminalIngredients) -> float:
    r"""
    Return the policy approximation error ``d``.

    .. math::

        d := \max\{0, (L - \rho) \tau\}

    It bounds what replacing ``J_pi`` by ``V_f`` can cost at the end of the horizon: for
    ``x`` in ``X_f(x_f)``, ``J_pi(x) - J_pi(x_f) - V_f(x, x_f) <= (L - rho) |x - x_f|``.

    Parameters
    ----------
    L : float
        A Lipschitz constant of ``J_pi`` (or an estimate of one).
    terminal : TerminalIngredients
        Gives ``tau`` and ``rho``.

    Returns
    -------
    float
        ``d``; it is 0 when ``rho >= L`` or ``tau = 0``.

    """
    return max(0.0, (float(L) - terminal.rho) * terminal.tau)
