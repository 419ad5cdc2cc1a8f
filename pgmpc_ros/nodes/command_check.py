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
The plant's check of a received command (no math here: the core's constraint functions).

A command is acceptable when it has ``n_u`` finite entries, lies within the input bounds,
meets the step's demand balance ``E u = e + D w(k)`` and keeps the next state within
its bounds, each within a tolerance. :func:`check_command` returns the reason a command
fails, so the caller can count and log it.
"""

import math

import numpy as np

from pgmpc_ros.core.problem import (balance_excess, balance_rhs, bounds_excess, EconomicOCP,
                                    state_violation)

#: Kinds of rejection, in the order they are checked (``names``: the command's names are
#: not ``u1..u5`` in some order, found when the message is read).
REASONS = ('names', 'size', 'finite', 'bounds', 'balance', 'state')


class CommandCheck:
    """
    Check commands against a problem's input and state constraints.

    Parameters
    ----------
    ocp : EconomicOCP
        The plant's model: bounds, ``E u = e`` and ``f``.
    tol : float
        Largest violation accepted (round-off of the solver).

    """

    def __init__(self, ocp: EconomicOCP, tol: float):
        self.ocp = ocp
        self.tol = float(tol)

    def __call__(self, x: np.ndarray, u: np.ndarray, w_k: np.ndarray):
        """
        Return ``(kind, reason)`` of the first failed check, or ``('', '')`` if ``u`` is fine.

        Parameters
        ----------
        x : numpy.ndarray
            The plant state the command would act on.
        u : numpy.ndarray
            The command.
        w_k : numpy.ndarray
            Step data ``w(k)``.

        Returns
        -------
        tuple of str
            The kind (one of :data:`REASONS`, or '') and a one-line reason.

        """
        ocp = self.ocp
        u = np.asarray(u, dtype=float).reshape(-1)
        if u.shape[0] != ocp.n_u:
            return 'size', f'command has {u.shape[0]} entries, expected {ocp.n_u}'
        values = u.tolist()
        if not all(map(math.isfinite, values)):
            return 'finite', 'command has a non-finite entry'
        bounds = bounds_excess(values, ocp.scalar.u_lb, ocp.scalar.u_ub)
        if bounds > self.tol:
            return 'bounds', f'command is outside the input bounds by {bounds:.3g}'
        rhs = balance_rhs(ocp, w_k).tolist()    # the balance of this step: e + D w(k)
        balance = max(bounds, balance_excess(ocp.scalar, values, rhs))   # = input_violation
        if balance > self.tol:
            return 'balance', f'command misses the demand balance by {balance:.3g}'
        beyond = state_violation(ocp, ocp.f(x, u, w_k))
        if beyond > self.tol:
            return 'state', f'command would take the state out of bounds by {beyond:.3g}'
        return '', ''
