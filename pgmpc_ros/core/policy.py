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
The guiding policy ``pi`` and its rollouts (paper, section II-B).

A policy is any callable ``pi(x, w) -> u`` of the battery state and the step data
``w = w(k)``, which is the paper's ``pi(x)`` on the time-augmented state. Assumption 2
asks that ``pi(x) in U`` and ``f(x, pi(x)) in X`` for every ``x in X``.
"""

import importlib
from typing import Callable, Tuple

import numpy as np

from pgmpc_ros.core.problem import EconomicOCP

Policy = Callable[[np.ndarray, np.ndarray], np.ndarray]


def phi_pi(ocp: EconomicOCP, policy: Policy, x: np.ndarray,
           w: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    r"""
    Roll the closed loop ``x+ = f(x, pi(x))`` out for ``len(w)`` steps.

    ``phi_pi(k; x)`` is the state at step ``k`` of that trajectory:

    .. math::

        \phi_\pi(0; x) = x, \qquad
        \phi_\pi(k + 1; x) = f\bigl(\phi_\pi(k; x), \pi(\phi_\pi(k; x))\bigr).

    Parameters
    ----------
    ocp : EconomicOCP
        Gives ``f``.
    policy : Policy
        The guiding policy ``pi``.
    x : numpy.ndarray
        Initial state ``phi_pi(0; x)``.
    w : numpy.ndarray
        Step data, shape ``(K, n_w)``: row ``j`` is ``w(k + j)``.

    Returns
    -------
    states : numpy.ndarray
        ``phi_pi(j; x)`` for ``j = 0..K``, shape ``(K + 1, n_x)``.
    inputs : numpy.ndarray
        ``pi(phi_pi(j; x))`` for ``j = 0..K-1``, shape ``(K, n_u)``.

    """
    w = np.asarray(w, dtype=float).reshape(-1, ocp.n_w)
    states = np.empty((w.shape[0] + 1, ocp.n_x))
    inputs = np.empty((w.shape[0], ocp.n_u))
    states[0] = np.asarray(x, dtype=float)
    for j in range(w.shape[0]):
        inputs[j] = policy(states[j], w[j])
        states[j + 1] = ocp.f(states[j], inputs[j], w[j])
    return states, inputs


def ell_pi(ocp: EconomicOCP, policy: Policy, x: np.ndarray, w: np.ndarray) -> np.ndarray:
    r"""
    Return the stage costs along the policy's rollout, for ``j = 0..len(w)-1``.

    .. math::

        \ell_\pi(j, x) := \ell\bigl(\phi_\pi(j; x), \pi(\phi_\pi(j; x))\bigr)
    """
    w = np.asarray(w, dtype=float).reshape(-1, ocp.n_w)
    states, inputs = phi_pi(ocp, policy, x, w)
    return np.array([float(ocp.l(states[j], inputs[j], w[j])) for j in range(w.shape[0])])


def J_pi(ocp: EconomicOCP, policy: Policy, x: np.ndarray, w: np.ndarray) -> float:
    r"""
    Return the value of the policy from ``x``, truncated after ``len(w)`` steps.

    .. math::

        J_\pi(x) := \sum_{k=0}^{\infty} \gamma^k \ell_\pi(k, x)
        \approx \sum_{k=0}^{K-1} \gamma^k \ell_\pi(k, x), \qquad K = \mathrm{len}(w).

    With ``gamma < 1`` choose ``w`` long enough that ``gamma^K`` times the largest stage
    cost is negligible (:func:`pgmpc_ros.core.theory.truncation_length`); the truncated sum
    satisfies the Bellman equation ``J_pi(x) = l(x, pi(x)) + gamma J_pi(f(x, pi(x)))``
    exactly when each side is cut at the same absolute step.

    Parameters
    ----------
    ocp : EconomicOCP
        Gives ``f``, ``l`` and ``gamma``.
    policy : Policy
        The guiding policy.
    x : numpy.ndarray
        The state.
    w : numpy.ndarray
        Step data from the step of ``x`` on, shape ``(K, n_w)``.

    Returns
    -------
    float
        The truncated discounted cost of the policy from ``x``.

    """
    costs = ell_pi(ocp, policy, x, w)
    return float(np.sum(ocp.gamma ** np.arange(costs.size) * costs))


def load_policy(spec: str, **kwargs) -> Policy:
    """
    Import a policy named ``module:Class`` (or ``module:function``) and instantiate it.

    Parameters
    ----------
    spec : str
        ``package.module:Name``.
    **kwargs
        Passed to ``Name`` when it is a class.

    Returns
    -------
    Policy
        The callable policy.

    Raises
    ------
    ValueError
        When ``spec`` is malformed, cannot be imported or is not callable.

    """
    module_name, sep, attr = spec.partition(':')
    if not sep or not module_name or not attr:
        raise ValueError(f"policy class must be written 'module:Name', got {spec!r}")
    try:
        target = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f'cannot import policy {spec!r}: {exc}') from None
    policy = target(**kwargs) if isinstance(target, type) else target
    if not callable(policy):
        raise ValueError(f'policy {spec!r} is not callable')
    return policy
