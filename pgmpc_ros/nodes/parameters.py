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
Parameter specifications of the nodes: name, default, description, range, read-only.

Each node declares its list once with :func:`declare`; the defaults here are the single
source of the code defaults (``config/pgmpc.yaml`` repeats them, a test checks they agree).
The model numbers default to :class:`~pgmpc_ros.energy.model.EnergyParams`.
"""

from dataclasses import dataclass, fields
import importlib
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np
from pgmpc_ros.core.policy import load_policy
from pgmpc_ros.energy.model import EnergyParams
from pgmpc_ros.energy.policies import DEFAULT_QUANTILE, DEFAULT_WINDOW
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)


class NodeConfigError(ValueError):
    """A parameter value or combination a node cannot run with (one-line message)."""


_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}


@dataclass(frozen=True)
class ParamSpec:
    """
    One ROS parameter.

    Attributes
    ----------
    name : str
        Parameter name.
    default : bool, int, float, str or list of float
        Default value; its Python type fixes the parameter type.
    description : str
        What the parameter means, with its unit.
    low, high : float or int, optional
        Inclusive range (numbers only).
    read_only : bool
        True unless the parameter may change while the node runs.

    """

    name: str
    default: object
    description: str
    low: Optional[float] = None
    high: Optional[float] = None
    read_only: bool = True

    @property
    def param_type(self) -> int:
        """Return the ``rcl_interfaces/ParameterType`` of the default."""
        if isinstance(self.default, (list, tuple)):
            return ParameterType.PARAMETER_DOUBLE_ARRAY
        return _TYPES[type(self.default)]

    def descriptor(self) -> ParameterDescriptor:
        """Return the ``ParameterDescriptor`` with the range, if any."""
        desc = ParameterDescriptor(name=self.name, type=self.param_type,
                                   description=self.description, read_only=self.read_only)
        if self.low is not None and self.param_type == ParameterType.PARAMETER_DOUBLE:
            desc.floating_point_range = [FloatingPointRange(
                from_value=float(self.low), to_value=float(self.high), step=0.0)]
        elif self.low is not None and self.param_type == ParameterType.PARAMETER_INTEGER:
            desc.integer_range = [IntegerRange(
                from_value=int(self.low), to_value=int(self.high), step=1)]
        return desc


_MODEL_DESCRIPTIONS = {
    'eta1': ('efficiency of the small battery', 1e-6, 1.0),
    'eta2': ('efficiency of the large battery', 1e-6, 1.0),
    'e_ref': ('demand per step, met by u1 + u4 + u5 [energy/step]', 1e-9, 1e9),
    'x1_max': ('capacity of the small battery [energy]', 1e-9, 1e12),
    'x2_max': ('capacity of the large battery [energy]', 1e-9, 1e12),
    'u_max': ('upper bound of every input [energy/step]', 1e-9, 1e9),
    'p_bar': ('price threshold of the rule-based policy', 0.0, 1e9),
    'u3_bar': ('charging rate of the rule-based policy [energy/step]', 1e-9, 1e9),
}
#: Model numbers every node needs; the policy numbers only matter where pi is evaluated.
PLANT_MODEL = ('eta1', 'eta2', 'e_ref', 'x1_max', 'x2_max', 'u_max')
POLICY_MODEL = PLANT_MODEL + ('p_bar', 'u3_bar')


#: ``state_tolerance`` of the nodes that check received states (pgmpc_node, policy_node).
STATE_TOLERANCE_SPEC = ParamSpec(
    'state_tolerance', 1.0,
    'kWh a received state may lie outside the battery bounds (a reading a hair below empty '
    'or above full; at least 1e-6): used as it is, no command may take it further out '
    '(states_outside); further out it is rejected', 0.0, 1e9)


#: ``demand`` of the nodes that plan or answer on the forecast (pgmpc_node, policy_node).
DEMAND_SPEC = ParamSpec(
    'demand', False,
    "plan with the demands e(k..k+N) in the forecast's effort (the plant's price_csv has a "
    "'demand' column): w(k) = (p(k), e(k)), u1 + u4 + u5 = e(k); false: e_ref. A forecast "
    'or query of the other form is rejected with the reason')


#: The guide policy's threshold (:mod:`pgmpc_ros.energy.policies`): the rule policy's
#: ``p_bar`` (``fixed``) or a quantile of the last ``p_bar_window`` prices.
GUIDE_SPECS = [
    ParamSpec('p_bar_mode', 'fixed', "'fixed' (p_bar) or 'trailing_quantile' (p_bar(k) = the "
              'p_bar_quantile of the last p_bar_window realised prices; the rule policy)'),
    ParamSpec('p_bar_window', DEFAULT_WINDOW, 'trailing_quantile: steps of past prices',
              1, 10_000_000),
    ParamSpec('p_bar_quantile', DEFAULT_QUANTILE, 'trailing_quantile: quantile in [0, 1]',
              0.0, 1.0),
]


def model_specs(names: Sequence[str]) -> List[ParamSpec]:
    """Return the specs of the named :class:`EnergyParams` fields, defaults from the dataclass."""
    defaults = {f.name: f.default for f in fields(EnergyParams)}
    specs = []
    for name in names:
        text, low, high = _MODEL_DESCRIPTIONS[name]
        specs.append(ParamSpec(name, float(defaults[name]), text, low, high))
    return specs


def energy_params(values: Dict[str, object], dt_s: Optional[float] = None) -> EnergyParams:
    """Build :class:`EnergyParams` from parameter values (``dt_s`` in seconds, if given)."""
    known = {f.name for f in fields(EnergyParams)}
    kwargs = {name: float(value) for name, value in values.items() if name in known}
    if dt_s is not None:
        kwargs['dt'] = float(dt_s) / 3600.0
    return EnergyParams(**kwargs)


def declare(node, specs: Sequence[ParamSpec]) -> Dict[str, object]:
    """Declare ``specs`` on ``node`` (once, with descriptors) and return their values."""
    node.declare_parameters('', [(s.name, s.default, s.descriptor()) for s in specs])
    return {s.name: node.get_parameter(s.name).value for s in specs}


def defaults(specs: Sequence[ParamSpec]) -> Dict[str, object]:
    """Return ``{name: default}`` of ``specs``."""
    return {s.name: s.default for s in specs}


def load_policy_class(spec: str, ocp, **kwargs) -> Callable:
    """
    Return an instance of the policy class ``spec`` (``module:Class``), checked on one call.

    ``policy_class`` names code the node runs on every step, so it must be a class whose
    instances are policies: callable as ``pi(x, w)`` and giving ``n_u`` finite numbers. One
    call at the middle of the state bounds, with step data 0, shows it before the node
    starts; a function or any other importable object (``os:system``) is refused unrun.

    Parameters
    ----------
    spec : str
        ``package.module:Class``.
    ocp : EconomicOCP
        Gives ``n_x``, ``n_w``, ``n_u`` and the state bounds of the call.
    **kwargs
        Passed to the class (``params=EnergyParams(...)``).

    Raises
    ------
    NodeConfigError
        With the reason, when ``spec`` cannot be imported, is not a class, or its instance
        is not such a policy.

    """
    module_name, _, attr = spec.partition(':')
    try:
        target = getattr(importlib.import_module(module_name), attr) if attr else None
    except (ImportError, AttributeError, ValueError):
        target = None           # load_policy gives the reason
    if target is not None and not isinstance(target, type):
        raise NodeConfigError(f'policy_class {spec!r} is a {type(target).__name__}, not a '
                              'class: expected module:Class whose instances are policies '
                              'pi(x, w) -> u')
    try:
        policy = load_policy(spec, **kwargs)
    except Exception as exc:  # noqa: B902 - any failure of foreign code is bad config
        raise NodeConfigError(f'policy_class {spec!r}: {exc}'.splitlines()[0]) from None
    x = (np.asarray(ocp.x_lb, dtype=float) + np.asarray(ocp.x_ub, dtype=float)) / 2.0
    try:
        u = np.asarray(policy(x, np.zeros(ocp.n_w)), dtype=float).reshape(-1)
    except Exception as exc:  # noqa: B902 - any failure of foreign code is bad config
        raise NodeConfigError(f'policy_class {spec!r}: pi(x, w) raised '
                              f'{type(exc).__name__}: {exc}'.splitlines()[0]) from None
    if u.size != ocp.n_u or not np.all(np.isfinite(u)):
        raise NodeConfigError(f'policy_class {spec!r}: pi(x, w) gave {u.size} numbers, '
                              f'expected {ocp.n_u} finite ones')
    return policy
