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
A site's configuration: the nodes' parameter file read into the energy example's data.

The file is the one the nodes take (``--ros-args --params-file``, ``config/pgmpc.yaml``):
top-level keys name nodes (``/**/pgmpc_node``, ``/site_001/plant_sim_node``,
``pgmpc_node``; ``/**`` holds parameters for every node), each with a ``ros__parameters``
mapping. The model, policy, horizon, discount and terminal ingredients come from the
controller's section (``pgmpc_node``), the initial state, step length, price file and forecast
mode from the plant's (``plant_sim_node``), so the commands run the site the nodes run.
Parameters the site does not set keep the code defaults.
"""

from dataclasses import dataclass, field, fields, replace
import math
from pathlib import Path
from typing import Dict, Mapping, Optional, Sequence

import numpy as np

from pgmpc_ros.core.problem import TerminalIngredients
from pgmpc_ros.energy.errors import ScenarioError
from pgmpc_ros.energy.forecast import DEFAULT_TZ, forecast_mode
from pgmpc_ros.energy.model import EnergyParams
from pgmpc_ros.energy.policies import guide_settings, GuideSettings
from pgmpc_ros.energy.price_profile import DEFAULT_X0
from pgmpc_ros.energy.prices import DEFAULT_DT_S, PriceSeries
from pgmpc_ros.energy.scenario import (make_terminal, PAPER_GAMMA, PAPER_HORIZON, PAPER_RHO,
                                       PAPER_TAU, Scenario)

CONTROLLER_NODE = 'pgmpc_node'
PLANT_NODE = 'plant_sim_node'
POLICY_NODE = 'policy_node'
NODES = (PLANT_NODE, CONTROLLER_NODE, POLICY_NODE)
#: Model numbers both the controller and the plant declare: a site file must agree on them.
PLANT_MODEL = ('eta1', 'eta2', 'e_ref', 'x1_max', 'x2_max', 'u_max')
#: Default policy of the nodes (``policy_class``).
DEFAULT_POLICY_CLASS = 'pgmpc_ros.energy.model:RulePolicy'


@dataclass(frozen=True)
class SiteConfig:
    """
    The numbers of one site, as its nodes would run it.

    Attributes
    ----------
    params : EnergyParams
        Model and rule-policy numbers (the controller's; ``dt`` from the plant's step).
    N : int
        Prediction horizon.
    gamma : float
        Discount factor.
    terminal : TerminalIngredients
        ``tau``, ``rho`` and the soft-terminal penalty.
    x0 : tuple of float
        The plant's initial battery energies ``(x1, x2)``.
    dt_s : float
        Control step in seconds.
    controller : str
        ``pgmpc`` or ``mpc``.
    policy_class : str
        ``module:Class`` of the guide policy.
    forecast : str
        ``perfect`` or ``day_ahead``.
    tz : str
        The market's IANA time zone.
    price_csv : str
        The plant's price file (``''``: the embedded profile).
    price_column, price_start, price_end, price_fill : str
        How the plant reads it (``''``: the loader's defaults).
    price_scale : float
        Factor on its prices.
    sections : dict
        Every node's parameters as read (``{'pgmpc_node': {...}, ...}``), for parameters
        this class does not name (an adaptive policy's settings).
    source : str
        The file read (``''``: the code defaults).

    """

    params: EnergyParams = EnergyParams()
    N: int = PAPER_HORIZON
    gamma: float = PAPER_GAMMA
    terminal: TerminalIngredients = field(
        default_factory=lambda: TerminalIngredients(PAPER_TAU, PAPER_RHO))
    x0: tuple = tuple(DEFAULT_X0)
    dt_s: float = DEFAULT_DT_S
    controller: str = 'pgmpc'
    policy_class: str = DEFAULT_POLICY_CLASS
    forecast: str = 'perfect'
    tz: str = DEFAULT_TZ
    price_csv: str = ''
    price_column: str = ''
    price_scale: float = 1.0
    price_start: str = ''
    price_end: str = ''
    price_fill: str = ''
    sections: Mapping[str, Mapping[str, object]] = field(default_factory=dict)
    source: str = ''

    def __post_init__(self):
        object.__setattr__(self, 'x0', tuple(float(v) for v in np.reshape(self.x0, -1)))

    def replace(self, **changes) -> 'SiteConfig':
        """Return a copy with some fields changed (command-line flags over the file)."""
        return replace(self, **changes)


def node_sections(data: object, where: str) -> Dict[str, Dict[str, object]]:
    """
    Return each node's ``ros__parameters`` of a parsed parameter file, by node name.

    The node name is the last component of a key (``/**/pgmpc_node`` and
    ``/site/pgmpc_node`` both give ``pgmpc_node``); a ``/**`` key's parameters go to
    every node, below the node's own.

    Raises
    ------
    ScenarioError
        Not a mapping of nodes to ``ros__parameters`` mappings.

    """
    if not isinstance(data, dict):
        raise ScenarioError(f'{where}: not a parameter file (a mapping of node names to '
                            'ros__parameters)')
    common, own = {}, {name: {} for name in NODES}
    for key, body in data.items():
        params = body.get('ros__parameters') if isinstance(body, dict) else None
        if not isinstance(params, dict):
            raise ScenarioError(f'{where}: {key!r} has no ros__parameters mapping')
        name = str(key).rstrip('/').split('/')[-1]
        if name in ('**', '*', ''):
            common.update(params)
        else:
            own.setdefault(name, {}).update(params)
    return {name: {**common, **params} for name, params in own.items()}


def _number(sections, node: str, name: str, default: float, where: str) -> float:
    value = sections[node].get(name, default)
    if isinstance(value, int) and not isinstance(value, bool):
        # as the nodes read the file: a DOUBLE parameter rejects an integer
        raise ScenarioError(f'{where}: {node}.{name} must be written as a double '
                            f'({value}.0), got {value!r}')
    if not isinstance(value, float) or not math.isfinite(value):
        raise ScenarioError(f'{where}: {node}.{name} must be a finite number, got {value!r}')
    return value


def _text(sections, node: str, name: str, default: str, where: str) -> str:
    value = sections[node].get(name, default)
    if not isinstance(value, str):
        raise ScenarioError(f'{where}: {node}.{name} must be a string, got {value!r}')
    return value


def _integer(sections, node: str, name: str, default: int, where: str) -> int:
    value = sections[node].get(name, default)
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(f'{where}: {node}.{name} must be an integer, got {value!r}')
    return value


def _energy_params(sections, dt_s: float, where: str) -> EnergyParams:
    """Return the controller's model numbers, after checking the plant's agree with them."""
    values = {}
    for f in fields(EnergyParams):
        if f.name == 'dt':
            continue
        values[f.name] = _number(sections, CONTROLLER_NODE, f.name, f.default, where)
        if f.name in PLANT_MODEL and f.name in sections[PLANT_NODE]:
            plant = _number(sections, PLANT_NODE, f.name, f.default, where)
            if plant != values[f.name]:
                raise ScenarioError(
                    f'{where}: {PLANT_NODE}.{f.name} = {plant:g} differs from '
                    f'{CONTROLLER_NODE}.{f.name} = {values[f.name]:g} (one model per site)')
    try:
        return EnergyParams(**values, dt=dt_s / 3600.0)
    except ValueError as exc:
        raise ScenarioError(f'{where}: {exc}') from None


def _x0(sections, params: EnergyParams, where: str) -> tuple:
    value = sections[PLANT_NODE].get('x0', list(DEFAULT_X0))
    try:
        x0 = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        x0 = np.array([])
    if x0.shape != (2,) or not np.all(np.isfinite(x0)):
        raise ScenarioError(f'{where}: {PLANT_NODE}.x0 must be two finite numbers, '
                            f'got {value!r}')
    if np.any(x0 < 0.0) or np.any(x0 > params.x_max):
        raise ScenarioError(f'{where}: {PLANT_NODE}.x0 = {list(x0)} is outside the battery '
                            f'bounds [0, {params.x1_max:g}] x [0, {params.x2_max:g}]')
    return tuple(x0.tolist())


def site_from_sections(sections: Mapping[str, Mapping[str, object]],
                       where: str = 'params') -> SiteConfig:
    """
    Build a :class:`SiteConfig` from the node sections of a parameter file.

    Parameters
    ----------
    sections : mapping
        ``{node name: {parameter: value}}`` (see :func:`node_sections`).
    where : str
        The file, for messages.

    Returns
    -------
    SiteConfig
        The site.

    Raises
    ------
    ScenarioError
        A value of the wrong type or out of range, or a plant model that differs from the
        controller's (one line naming the file and the parameter).

    """
    sections = {name: dict(sections.get(name, {})) for name in set(NODES) | set(sections)}
    dt_s = _number(sections, PLANT_NODE, 'dt', DEFAULT_DT_S, where)
    if dt_s <= 0.0:
        raise ScenarioError(f'{where}: {PLANT_NODE}.dt must be > 0, got {dt_s:g}')
    params = _energy_params(sections, dt_s, where)
    N = _integer(sections, CONTROLLER_NODE, 'horizon', PAPER_HORIZON, where)
    if N < 1:
        raise ScenarioError(f'{where}: {CONTROLLER_NODE}.horizon must be >= 1, got {N}')
    plant_horizon = sections[PLANT_NODE].get('horizon', N + 1)
    if isinstance(plant_horizon, bool) or not isinstance(plant_horizon, int) \
            or plant_horizon < N + 1:
        raise ScenarioError(f'{where}: {PLANT_NODE}.horizon = {plant_horizon!r} must be at '
                            f'least {CONTROLLER_NODE}.horizon + 1 = {N + 1} (the forecast '
                            'length)')
    gamma = _number(sections, CONTROLLER_NODE, 'gamma', PAPER_GAMMA, where)
    if not 0.0 < gamma <= 1.0:
        raise ScenarioError(f'{where}: {CONTROLLER_NODE}.gamma must lie in (0, 1], '
                            f'got {gamma:g}')
    try:
        terminal = make_terminal(_number(sections, CONTROLLER_NODE, 'tau', PAPER_TAU, where),
                                 _number(sections, CONTROLLER_NODE, 'rho', PAPER_RHO, where))
        terminal = replace(terminal, slack_penalty=_number(
            sections, CONTROLLER_NODE, 'terminal_slack_penalty', 0.0, where))
        forecast = forecast_mode(_text(sections, PLANT_NODE, 'forecast', 'perfect', where))
    except (ScenarioError, ValueError) as exc:
        raise ScenarioError(f'{where}: {exc}') from None
    controller = _text(sections, CONTROLLER_NODE, 'controller', 'pgmpc', where)
    if controller not in ('pgmpc', 'mpc'):
        raise ScenarioError(f'{where}: {CONTROLLER_NODE}.controller must be pgmpc or mpc, '
                            f'got {controller!r}')
    return SiteConfig(
        params=params, N=N, gamma=gamma, terminal=terminal, x0=_x0(sections, params, where),
        dt_s=dt_s, controller=controller,
        policy_class=_text(sections, CONTROLLER_NODE, 'policy_class', DEFAULT_POLICY_CLASS,
                           where),
        forecast=forecast, tz=_text(sections, PLANT_NODE, 'time_zone', DEFAULT_TZ, where),
        price_csv=_text(sections, PLANT_NODE, 'price_csv', '', where),
        price_column=_text(sections, PLANT_NODE, 'price_column', '', where),
        price_scale=_number(sections, PLANT_NODE, 'price_scale', 1.0, where),
        price_start=_text(sections, PLANT_NODE, 'price_start', '', where),
        price_end=_text(sections, PLANT_NODE, 'price_end', '', where),
        price_fill=_text(sections, PLANT_NODE, 'price_fill', '', where),
        sections=sections, source=where)


def load_site(path: Optional[str]) -> SiteConfig:
    """
    Read a site from a parameter file in the nodes' format (None: the code defaults).

    Parameters
    ----------
    path : str or pathlib.Path or None
        The YAML file.

    Returns
    -------
    SiteConfig
        The site.

    Raises
    ------
    ScenarioError
        Missing file, not YAML (with its line), or a bad value (see
        :func:`site_from_sections`).

    """
    if path is None:
        return SiteConfig()
    import yaml

    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f'parameter file not found: {path}')
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        line = f':{mark.line + 1}' if mark is not None else ''
        problem = getattr(exc, 'problem', None) or 'not YAML'
        raise ScenarioError(f'{path}{line}: {problem}') from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f'cannot read parameter file {path}: {exc}') from None
    return site_from_sections(node_sections(data, str(path)), str(path))


def site_scenario(site: SiteConfig, series: PriceSeries, steps: Optional[int] = None,
                  x0: Optional[Sequence[float]] = None,
                  history: Optional[Sequence[float]] = None) -> Scenario:
    """
    Return the :class:`~pgmpc_ros.energy.scenario.Scenario` of ``site`` on a price series.

    Parameters
    ----------
    site : SiteConfig
        The site (model, horizon, terminal ingredients, forecast mode and time zone).
    series : PriceSeries
        The realised prices, on steps of ``site.dt_s``.
    steps : int, optional
        Closed-loop steps; default all the series supports (``series.steps - N``).
    x0 : sequence of float, optional
        Initial state; default the site's.
    history : sequence of float, optional
        Realised prices before the series, the guide policy's record (default none).

    Returns
    -------
    Scenario
        The run, guided by the site's guide policy (:func:`site_guide`).

    Raises
    ------
    ScenarioError
        The series' step is not the site's, the series is too short, or a bad guide
        policy parameter.

    """
    if series.dt_s != site.dt_s:
        raise ScenarioError(f'the price series has steps of {series.dt_s:g} s, the site '
                            f'{site.dt_s:g} s')
    return Scenario(prices=series.prices, x0=np.array(site.x0 if x0 is None else x0),
                    steps=series.steps - site.N if steps is None else steps, N=site.N,
                    gamma=site.gamma, terminal=site.terminal, params=site.params,
                    start=series.start, forecast=site.forecast, tz=site.tz,
                    guide=site_guide(site), history=() if history is None else history,
                    demand=series.demand)


def site_guide(site: SiteConfig) -> GuideSettings:
    """
    Return the guide policy of a site: its controller's ``p_bar_mode``, ... (defaults else).

    Raises
    ------
    ScenarioError
        A value of the wrong type or out of range (one line naming the file).

    """
    try:
        return guide_settings(site.sections.get(CONTROLLER_NODE, {}))
    except ValueError as exc:
        raise ScenarioError(f'{site.source or "params"}: {exc}') from None
