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
Figures: the paper's Figure 1 from trajectories, and the tau x rho sweep heatmaps.

Matplotlib's Agg canvas is used directly (no pyplot, no display, no global figure state),
so the functions are safe in worker processes and headless CI. Nothing here imports rclpy.
"""

from dataclasses import dataclass
from pathlib import Path
import re
from typing import Dict, Mapping, Optional, Sequence, Tuple, Union

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle
from matplotlib.ticker import MultipleLocator, StrMethodFormatter
import numpy as np

from pgmpc_ros import interface

#: Paper order of the four controller panels of Figure 1, and their titles.
FIGURE1_ORDER = ('mpc', 'policy', 'pgmpc', 'optimum')
CONTROLLER_TITLES = {
    'mpc': 'Standard MPC',
    'policy': 'Rule-based policy',
    'pgmpc': 'PG-MPC',
    'optimum': 'Full-horizon optimum',
}
#: Battery capacities the paper normalises by (``100 x1 / 2400``, ``100 x2 / 33600``).
X_MAX = (2400.0, 33600.0)
STEPS_PER_DAY = 48
_COLOURS = ('tab:blue', 'tab:orange')
_LABEL_BOX = {'boxstyle': 'round,pad=0.25', 'facecolor': 'white', 'alpha': 0.8,
              'edgecolor': 'none'}


@dataclass(frozen=True)
class Trajectory:
    """
    What Figure 1 needs of one run.

    Attributes
    ----------
    x1, x2 : numpy.ndarray
        Battery energies ``x1(k)`` and ``x2(k)``, ``k = 0..T``.
    total_cost : float
        ``sum_k l(x(k), u(k))``.

    """

    x1: np.ndarray
    x2: np.ndarray
    total_cost: float


RunLike = Union[Trajectory, Tuple[np.ndarray, np.ndarray, float], object]


def as_trajectory(run: RunLike) -> Trajectory:
    """
    Return a :class:`Trajectory` from a ``ClosedLoopResult``, a tuple or a Trajectory.

    Parameters
    ----------
    run : Trajectory, tuple or ClosedLoopResult
        ``(x1, x2, total_cost)``, or anything with ``states`` (``(T + 1, 2)``) and
        ``total_cost``.

    Returns
    -------
    Trajectory
        The trajectory as float arrays.

    """
    if isinstance(run, Trajectory):
        return run
    if hasattr(run, 'states') and hasattr(run, 'total_cost'):
        states = np.asarray(run.states, dtype=float)
        return Trajectory(states[:, 0], states[:, 1], float(run.total_cost))
    x1, x2, cost = run
    return Trajectory(np.asarray(x1, float).reshape(-1), np.asarray(x2, float).reshape(-1),
                      float(cost))


def panel_order(names: Sequence[str]) -> list:
    """Return ``names`` in the paper's panel order; unknown names follow in given order."""
    known = [name for name in FIGURE1_ORDER if name in names]
    return known + [name for name in names if name not in FIGURE1_ORDER]


def panel_title(name: str, cost: float, optimum_cost: Optional[float] = None) -> str:
    """Return a panel title: controller name, total cost and, when known, % above optimum."""
    title = f'{CONTROLLER_TITLES.get(name, name)}: total cost {cost:,.0f}'
    if name != 'optimum' and optimum_cost is not None and optimum_cost > 1e-6:
        title += f' ({100.0 * (cost - optimum_cost) / optimum_cost:+.1f}% vs optimum)'
    return title


def _days(n: int, steps_per_day: float) -> np.ndarray:
    return np.arange(n) / steps_per_day


def _price_panel(ax, prices: np.ndarray, n_price: int, steps_per_day: float,
                 p_bar: Optional[float]) -> None:
    """Draw ``p(k)`` for ``k < n_price`` as a step line, and the policy's threshold."""
    # p(k) holds over [k, k + 1): repeat the last price so the line reaches the end.
    ax.step(_days(n_price + 1, steps_per_day),
            np.append(prices[:n_price], prices[n_price - 1]), where='post',
            color='black', linewidth=0.9, label='price p(k)')
    if p_bar is not None:
        ax.axhline(p_bar, color='tab:red', linestyle='--', linewidth=0.9,
                   label=f'policy threshold p\u0304 = {p_bar:g}')
    ax.set_ylabel('price p(k)')
    ax.set_title('Energy price p(k)', loc='left')
    ax.margins(y=0.12)
    ax.grid(alpha=0.3)


def _state_panel(ax, traj: Trajectory, x_max: Tuple[float, float], daily_ticks: bool,
                 steps_per_day: float) -> None:
    """Draw both batteries' charge in % of their capacities over days."""
    t = _days(traj.x1.size, steps_per_day)
    ax.plot(t, 100.0 * traj.x1 / x_max[0], color=_COLOURS[0], linewidth=1.0,
            label=f'small battery 100\u00b7x\u2081/{x_max[0]:g}')
    ax.plot(t, 100.0 * traj.x2 / x_max[1], color=_COLOURS[1], linewidth=1.4,
            label=f'large battery 100\u00b7x\u2082/{x_max[1]:g}')
    ax.set_ylim(-5.0, 105.0)
    ax.set_yticks([0, 25, 50, 75, 100])
    ax.set_ylabel('charge [%]')
    if daily_ticks:   # a minor tick (and grid line) per day
        ax.xaxis.set_minor_locator(MultipleLocator(1.0))
        ax.grid(which='minor', axis='x', alpha=0.12)


def figure1(prices: Sequence[float], runs: Mapping[str, RunLike], path=None,
            steps_per_day: float = STEPS_PER_DAY, x_max: Tuple[float, float] = X_MAX,
            p_bar: Optional[float] = 2.0, dpi: int = 120) -> Figure:
    """
    Draw the paper's Figure 1 and save it to ``path`` (PNG, or any matplotlib format).

    Top panel: the price ``p(k)``; below, one panel per controller (paper order: standard
    MPC, rule-based policy, PG-MPC, full-horizon optimum) with ``100 x1 / 2400`` and
    ``100 x2 / 33600`` over days, titled with the controller's total cost.

    Parameters
    ----------
    prices : sequence of float
        ``p(k)``; only the first ``T`` entries (the episode) are drawn.
    runs : mapping
        Controller name -> ``ClosedLoopResult``, :class:`Trajectory` or
        ``(x1, x2, total_cost)``.
    path : str or pathlib.Path, optional
        Where to save; nothing is written when None.
    steps_per_day : float
        Steps per day on the x axis (48 half-hour steps).
    x_max : tuple of float
        Capacities the states are normalised by.
    p_bar : float or None
        The rule policy's price threshold, drawn dashed on the price panel (None: not drawn).
    dpi : int
        Resolution of the saved image.

    Returns
    -------
    matplotlib.figure.Figure
        The figure; ``fig.axes`` holds ``1 + len(runs)`` panels, price first.

    Raises
    ------
    ValueError
        No runs, or fewer prices than steps.

    """
    if not runs:
        raise ValueError('figure1 needs at least one run')
    names = panel_order(list(runs))
    trajs = {name: as_trajectory(runs[name]) for name in names}
    steps = max(traj.x1.size for traj in trajs.values()) - 1
    prices = np.asarray(prices, dtype=float).reshape(-1)
    if prices.size < max(steps, 1):
        raise ValueError(f'need {steps} prices for {steps} steps, got {prices.size}')
    optimum_cost = trajs['optimum'].total_cost if 'optimum' in trajs else None

    fig = Figure(figsize=(10.0, 2.0 + 2.0 * len(names)), dpi=dpi, layout='constrained')
    FigureCanvasAgg(fig)
    axes = fig.subplots(1 + len(names), 1, sharex=True,
                        gridspec_kw={'height_ratios': [0.8] + [1.0] * len(names)})
    axes = np.atleast_1d(axes)
    price_ax = axes[0]
    _price_panel(price_ax, prices, max(steps, 1), steps_per_day, p_bar)
    for ax, name in zip(axes[1:], names):
        _state_panel(ax, trajs[name], x_max, steps / steps_per_day <= 60, steps_per_day)
        ax.set_title(panel_title(name, trajs[name].total_cost, optimum_cost), loc='left')
        ax.grid(alpha=0.3)
    handles, labels = price_ax.get_legend_handles_labels()
    more = axes[1].get_legend_handles_labels()
    fig.legend(handles + more[0], labels + more[1], loc='outside upper center',
               ncol=len(labels) + len(more[1]), fontsize='small', frameon=False)
    axes[-1].set_xlabel('time [days]')
    axes[-1].set_xlim(0.0, steps / steps_per_day if steps else 1.0)
    if path is not None:
        fig.savefig(Path(path))
    return fig


def _cell_text(value: float, fmt: str) -> str:
    return '' if not np.isfinite(value) else format(value, fmt)


def _heatmap(fig: Figure, ax, data: np.ndarray, label: str, fmt: str, cmap: str,
             d_zero: np.ndarray) -> None:
    """Draw ``data`` as a heatmap with its colour bar, each cell labelled, ``d = 0`` hatched."""
    image = ax.imshow(np.ma.masked_invalid(data), cmap=cmap + '_r', aspect='auto',
                      origin='lower')
    bar = fig.colorbar(image, ax=ax, label=label, shrink=0.9)
    bar.formatter = StrMethodFormatter('{x:' + fmt.replace('.1f', '.0f') + '}')
    bar.update_ticks()
    for i in range(data.shape[0]):
        for j in range(data.shape[1]):
            if d_zero[i, j]:
                ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1.0, 1.0, fill=False,
                                       hatch='/', edgecolor=(1.0, 1.0, 1.0, 0.7),
                                       linewidth=0.0))
            text = _cell_text(data[i, j], fmt)
            if text:
                ax.text(j, i, text, ha='center', va='center', fontsize='medium',
                        color='black', bbox=_LABEL_BOX)


def sweep_heatmaps(taus: Sequence[float], rhos: Sequence[float], cost: np.ndarray,
                   pct: np.ndarray, d_zero: np.ndarray, path=None,
                   chosen: Optional[Tuple[int, int]] = None,
                   lipschitz: Optional[float] = None, dpi: int = 120) -> Figure:
    """
    Draw the sweep heatmaps of total cost and % above the optimum over (tau, rho).

    Rows are ``tau``, columns ``rho``; NaN cells (not run, or no optimum) stay blank.
    Cells with ``d = max{0, (L - rho) tau} = 0`` are hatched.

    Parameters
    ----------
    taus, rhos : sequence of float
        Grid values (rows, columns).
    cost, pct : numpy.ndarray
        ``(len(taus), len(rhos))`` total cost and % above optimum.
    d_zero : numpy.ndarray of bool
        ``(len(taus), len(rhos))``: True where ``d = 0`` is known.
    path : str or pathlib.Path, optional
        Where to save; nothing is written when None.
    chosen : tuple of int, optional
        ``(i_tau, j_rho)`` of the cell picked by the paper's order, outlined.
    lipschitz : float, optional
        The bound on ``L`` used for the marking (shown in the legend).
    dpi : int
        Resolution of the saved image.

    Returns
    -------
    matplotlib.figure.Figure
        The figure with two heatmap axes (plus their colour bars).

    """
    cost = np.asarray(cost, dtype=float)
    pct = np.asarray(pct, dtype=float)
    d_zero = np.asarray(d_zero, dtype=bool)
    shape = (len(taus), len(rhos))
    for name, arr in (('cost', cost), ('pct', pct), ('d_zero', d_zero)):
        if arr.shape != shape:
            raise ValueError(f'{name} has shape {arr.shape}, expected {shape}')
    width = max(9.0, 2.0 * (2.5 + 0.9 * len(rhos)))
    fig = Figure(figsize=(width, 1.8 + 0.55 * len(taus) + 1.0), dpi=dpi, layout='constrained')
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    panels = ((axes[0], cost, 'total cost', ',.0f', 'viridis'),
              (axes[1], pct, '% above full-horizon optimum', '.1f', 'magma'))
    for ax, data, label, fmt, cmap in panels:
        _heatmap(fig, ax, data, label, fmt, cmap, d_zero)
        if chosen is not None:
            ax.add_patch(Rectangle((chosen[1] - 0.5, chosen[0] - 0.5), 1.0, 1.0, fill=False,
                                   edgecolor='red', linewidth=2.5))
        ax.set_xticks(range(shape[1]), [f'{rho:g}' for rho in rhos])
        ax.set_yticks(range(shape[0]), [f'{tau:g}' for tau in taus])
        ax.set_xlabel('terminal weight \u03c1')
        ax.set_ylabel('terminal radius \u03c4')
        ax.set_title(label.capitalize() if label[0].isalpha() else label)
    bound = '' if lipschitz is None else f' or \u03c1 \u2265 L = {lipschitz:.3g}'
    handles = [Patch(facecolor='grey', hatch='/', edgecolor='white',
                     label=f'd = 0 (\u03c4 = 0{bound})')]
    if chosen is not None:
        handles.append(Patch(facecolor='none', edgecolor='red', linewidth=2.0,
                             label='pick: \u03c4 first (at fixed \u03c1), then \u03c1'))
    fig.legend(handles=handles, loc='outside lower center', ncol=len(handles),
               fontsize='medium', frameon=False)
    if path is not None:
        fig.savefig(Path(path))
    return fig


# --- trajectories from bags -------------------------------------------------------------

_NAME_PATTERNS = (
    ('pgmpc', re.compile(r'(^|[^a-z])(pg[-_]?mpc)([^a-z]|$)')),
    ('optimum', re.compile(r'(^|[^a-z])(optimum|optimal|opt)([^a-z]|$)')),
    ('policy', re.compile(r'(^|[^a-z])(policy|rule)([^a-z]|$)')),
    ('mpc', re.compile(r'(^|[^a-z])(mpc|standard)([^a-z]|$)')),
)


def controller_from_name(name: str) -> Optional[str]:
    """
    Return the controller a bag's file or directory name names, or None.

    ``pgmpc``/``pg_mpc``, ``optimum``/``opt``, ``policy``/``rule`` and ``mpc``/``standard``
    are recognised as whole words (``run_pgmpc_0`` is PG-MPC, not standard MPC).
    """
    stem = Path(str(name).rstrip('/')).name.lower()
    for controller, pattern in _NAME_PATTERNS:
        if pattern.search(stem):
            return controller
    return None


@dataclass(frozen=True)
class BagRun:
    """
    One controller's run read from its bag.

    Attributes
    ----------
    name : str
        Controller name (``mpc``, ``policy``, ``pgmpc``, ``optimum`` or the given one).
    trajectory : Trajectory
        States by step (NaN at steps without a state message) and the total cost.
    prices : numpy.ndarray
        ``p(k)`` by step (the first entry of each price forecast; NaN where missing).
    dt_s : float
        Step length in seconds.

    """

    name: str
    trajectory: Trajectory
    prices: np.ndarray
    dt_s: float


def _by_step(steps: np.ndarray, values: np.ndarray, length: int) -> np.ndarray:
    """Place ``values`` (``(n, ...)``) at their steps in a NaN array of ``length`` rows."""
    out = np.full((length,) + values.shape[1:], np.nan)
    keep = (steps >= 0) & (steps < length)
    out[steps[keep]] = values[keep]
    return out


def bag_controller(path, label: str = '') -> Optional[str]:
    """
    Return the controller a bag records: its recorded label, else its directory name.

    The label is what :class:`pgmpc_ros.bags.BagWriter` was given (``label='pgmpc'``);
    either is matched by :func:`controller_from_name`.
    """
    if label in FIGURE1_ORDER:
        return label
    return controller_from_name(label) or controller_from_name(str(path))


def trajectories_from_bag(path, name: Optional[str] = None) -> BagRun:
    """
    Read one controller's run from a rosbag2 bag (via :func:`pgmpc_ros.bags.read_run`).

    States come from ``/plant/state``, prices from ``/plant/price_forecast`` (its first
    entry), the total cost from the last ``/plant/cost`` value (the plant's accumulated
    cost, ``RunTrajectories.total_cost``) or, when that topic is empty, from
    ``sum_k p(k) (u1 + u2 + u3)`` over ``/pgmpc/command``.

    Parameters
    ----------
    path : str or pathlib.Path
        The bag directory.
    name : str, optional
        Controller name; by default :func:`bag_controller`.

    Returns
    -------
    BagRun
        The run.

    Raises
    ------
    pgmpc_ros.bags.BagError
        The bag cannot be read.
    ValueError
        The controller cannot be told, or the bag holds no state.

    """
    from pgmpc_ros.bags import read_run
    if not Path(path).is_dir():
        raise ValueError(f'bag not found: {path}')
    data = read_run(path)
    name = name or bag_controller(path, data.label)
    if name is None:
        raise ValueError(f'cannot tell the controller of bag {path}: name it NAME=BAG '
                         f'(NAME one of {", ".join(FIGURE1_ORDER)})')
    if not data.state_steps.size:
        raise ValueError(f'bag {path} holds no {interface.STATE} messages')
    length = int(data.state_steps.max()) + 1
    states = _by_step(data.state_steps, data.x, length)
    prices = _by_step(data.price_steps, data.prices, length - 1) if length > 1 else \
        np.zeros(0)
    cost = data.total_cost
    if not np.isfinite(cost):
        u = _by_step(data.command_steps, data.u, length - 1)
        cost = float(np.nansum(prices * u[:, :3].sum(axis=1))) if u.size else np.nan
    return BagRun(name, Trajectory(states[:, 0], states[:, 1], float(cost)), prices,
                  data.dt_s)


def optimum_from_run(run: BagRun) -> Trajectory:
    """
    Return the full-horizon optimum over the prices and from the initial state of ``run``.

    Uses the default model numbers (:class:`pgmpc_ros.energy.model.EnergyParams`).
    """
    from pgmpc_ros.core.closed_loop import full_horizon_optimum
    from pgmpc_ros.energy.model import energy_ocp, EnergyParams
    from pgmpc_ros.solvers.factory import optimum_solver
    steps = run.trajectory.x1.size - 1
    x0 = np.array([run.trajectory.x1[0], run.trajectory.x2[0]])
    prices = run.prices[:steps]
    if steps < 1 or not np.all(np.isfinite(x0)) or not np.all(np.isfinite(prices)):
        raise ValueError('the bag lacks the initial state or a price of some step: '
                         'cannot compute the full-horizon optimum')
    ocp = energy_ocp(EnergyParams(), 1, 1.0)
    return as_trajectory(full_horizon_optimum(ocp, x0, prices.reshape(-1, 1), steps,
                                              optimum_solver))


def parse_bag_argument(text: str) -> Tuple[Optional[str], str]:
    """Split ``NAME=BAG`` into ``(NAME, BAG)``; a plain ``BAG`` gives ``(None, BAG)``."""
    name, sep, bag = text.partition('=')
    if sep and name in FIGURE1_ORDER:
        return name, bag
    return None, text


def figure1_from_bags(bags: Sequence, path, add_optimum: bool = True,
                      extra_runs: Optional[Mapping[str, RunLike]] = None) -> Figure:
    """
    Draw Figure 1 from one bag per controller and save it to ``path``.

    Parameters
    ----------
    bags : sequence of str or pathlib.Path
        Bag directories, directories holding one bag per controller (as
        :func:`pgmpc_ros.bags.find_bags` finds them), or ``NAME=BAG`` strings naming the
        controller of one bag; the controller is otherwise told by :func:`bag_controller`.
    path : str or pathlib.Path
        The image to write.
    add_optimum : bool
        Compute the full-horizon optimum from the bags' prices and initial state when
        neither a bag nor ``extra_runs`` has it.
    extra_runs : mapping, optional
        Runs of controllers without a bag (e.g. ``pgmpc_demo``'s core baselines), name ->
        ``ClosedLoopResult`` or as :func:`figure1` takes them; a bag of the same
        controller takes precedence.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (see :func:`figure1`).

    Raises
    ------
    ValueError
        Two bags of the same controller, a controller that cannot be told, or no bags.
    pgmpc_ros.bags.BagError
        A bag cannot be read.

    """
    from pgmpc_ros.bags import find_bags
    runs: Dict[str, BagRun] = {}
    for arg in bags:
        name, bag = parse_bag_argument(str(arg))
        if not Path(bag).is_dir():
            raise ValueError(f'bag not found: {bag}')
        for one in ([bag] if name else find_bags(bag)):
            run = trajectories_from_bag(one, name)
            if run.name in runs:
                raise ValueError(f'two bags of controller {run.name!r}: name them NAME=BAG')
            runs[run.name] = run
    if not runs:
        raise ValueError('no bags given')
    longest = max(runs.values(), key=lambda r: r.prices.size)
    trajs: Dict[str, Trajectory] = {name: as_trajectory(r)
                                    for name, r in (extra_runs or {}).items()}
    trajs.update({name: r.trajectory for name, r in runs.items()})
    if add_optimum and 'optimum' not in trajs:
        trajs['optimum'] = optimum_from_run(longest)
    return figure1(longest.prices, trajs, path, steps_per_day=86400.0 / longest.dt_s)
