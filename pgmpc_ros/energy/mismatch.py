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
The model-mismatch study: the controllers on a plant that differs from their model.

Three differences, each seeded and switchable:

* **efficiency**: the plant's large battery has ``eta2_plant`` (e.g. 0.93) where the model
  has ``eta2`` (0.95): it stores less when charged and gives less when discharged;
* **demand**: the plant's demand is ``D(k) = E_ref (1 + d(k))`` with ``d(k)`` uniform in
  ``[-demand_noise, demand_noise]``, while the model keeps ``E_ref``;
* **price forecast**: the controller sees ``p_hat(k + j) = p(k + j) (1 + price_noise e)``,
  ``e`` standard normal and fresh at every step, for ``j >= 1`` (the current price is
  known); the cost is paid at the true price.

How the plant (:class:`MismatchPlant`) executes a command ``u``:

1. The battery set-points ``u2..u5`` are executed, except that the batteries follow the
   load and never export: ``u5_real = min(u5, D)``, then ``u4_real = min(u4, D - u5_real)``.
2. The grid covers the rest of the demand: ``u1_real = D - u4_real - u5_real >= 0``
   (the commanded ``u1`` is what the controller expected the grid to give).
3. The energies follow the plant's efficiencies. An energy that would leave
   ``[0, x_max]`` by more than :data:`PHYSICAL_TOL` is a **violation of the plant's
   physical bounds**: it is counted (with its size) and then the battery management cuts
   off (the energy stops at the bound, the grid supplies what the battery could not).
4. The cost is what the site pays: ``p(k) (u1_real + u2_real + u3_real)``.

Each controller is wrapped in :class:`GuardedController`, which passes every command
through :func:`pgmpc_ros.core.safety.safe_command` with the grid-only fallback and, as
pessimistic models, the model with ``eta2 - eta2_margin`` and ``min(1, eta2 + margin)``
(the efficiency uncertainty the site's operator states; the plant's value is not used).
"""

from dataclasses import asdict, dataclass, replace
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np

from pgmpc_ros.core.closed_loop import simulate
from pgmpc_ros.core.pgmpc import Decision, SAFE
from pgmpc_ros.core.problem import EconomicOCP
from pgmpc_ros.core.safety import safe_command
from pgmpc_ros.energy.model import energy_ocp, EnergyParams, grid_only_input
from pgmpc_ros.energy.policies import ObservingController
from pgmpc_ros.energy.runs import on_forecast, scenario_controller, scenario_policy
from pgmpc_ros.energy.scenario import Scenario

#: An energy beyond its bound by more than this (kWh) counts as a physical violation.
PHYSICAL_TOL = 1e-6
#: Controllers the study runs by default (the full-horizon optimum is open loop).
MISMATCH_CONTROLLERS = ('pgmpc', 'mpc', 'policy')
COLUMNS = ('controller', 'nominal_cost', 'mismatched_cost', 'change_pct', 'violations',
           'nominal_violations', 'interventions', 'recentres')


@dataclass(frozen=True)
class MismatchConfig:
    """
    The plant's differences from the model.

    Attributes
    ----------
    eta2_plant : float
        The plant's large-battery efficiency.
    demand_noise : float
        Half-width of the relative uniform demand noise.
    price_noise : float
        Relative standard deviation of the price forecast noise.
    eta2_margin : float
        Efficiency uncertainty the safety check assumes around the model's ``eta2``.
    seed : int
        Seed of the demand and forecast noise.

    """

    eta2_plant: float = 0.93
    demand_noise: float = 0.10
    price_noise: float = 0.10
    eta2_margin: float = 0.03
    seed: int = 0

    def __post_init__(self):
        if not (0.0 < self.eta2_plant <= 1.0):
            raise ValueError(f'eta2_plant must lie in (0, 1], got {self.eta2_plant}')
        for name in ('demand_noise', 'price_noise', 'eta2_margin'):
            value = getattr(self, name)
            if not (np.isfinite(value) and 0.0 <= value < 1.0):
                raise ValueError(f'{name} must lie in [0, 1), got {value}')
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) \
                or self.seed < 0:
            raise ValueError(f'seed must be an integer >= 0, got {self.seed!r}')


def nominal_config(config: MismatchConfig, params: EnergyParams) -> MismatchConfig:
    """Return ``config`` without differences (same safety margin, plant = model)."""
    return replace(config, eta2_plant=params.eta2, demand_noise=0.0, price_noise=0.0)


def demand_profile(params: EnergyParams, steps: int, noise: float, seed: int) -> np.ndarray:
    """Return the plant's demand ``D(k) = E_ref (1 + d(k))``, ``d(k)`` uniform in +-noise."""
    rng = np.random.default_rng([seed, 1])
    return params.e_ref * (1.0 + noise * rng.uniform(-1.0, 1.0, steps))


class MismatchPlant:
    """
    The plant ``plant(k, x, u, w_k) -> x+`` of the study; it records what really happened.

    Parameters
    ----------
    params : EnergyParams
        The model's numbers (capacities, ``eta1``).
    eta2 : float
        The plant's large-battery efficiency.
    demand : numpy.ndarray
        ``D(k)`` per step.

    """

    def __init__(self, params: EnergyParams, eta2: float, demand: np.ndarray):
        self.params, self.eta2, self.demand = params, float(eta2), np.asarray(demand, float)
        self.reset()

    def reset(self) -> None:
        """Forget the record."""
        self.real_inputs: List[np.ndarray] = []
        self.costs: List[float] = []
        self.violations = 0
        self.worst_violation = 0.0

    def __call__(self, k: int, x: np.ndarray, u: np.ndarray, w_k: np.ndarray) -> np.ndarray:
        """Execute ``u`` at step ``k`` from ``x``; return the next energies."""
        p, eta1, eta2 = self.params, self.params.eta1, self.eta2
        demand = float(self.demand[k])
        u = np.asarray(u, dtype=float)
        command_excess = max(0.0, float(np.max(-u)), float(np.max(u - p.u_max)))
        if not np.all(np.isfinite(u)) or command_excess > PHYSICAL_TOL:
            self._violation(command_excess if np.all(np.isfinite(u)) else float('inf'))
            u = np.clip(np.nan_to_num(u), 0.0, p.u_max)
        u2, u3 = u[1], u[2]
        u5 = min(u[4], demand)
        u4 = min(u[3], demand - u5)
        x1 = x[0] + eta1 * u2 - u4 / eta1
        x2 = x[1] + eta2 * u3 - u5 / eta2
        x1, u2, u4 = self._cut_off(x1, p.x1_max, eta1, u2, u4)
        x2, u3, u5 = self._cut_off(x2, p.x2_max, eta2, u3, u5)
        real = np.array([demand - u4 - u5, u2, u3, u4, u5])
        self.real_inputs.append(real)
        self.costs.append(float(w_k[0]) * float(real[0] + real[1] + real[2]))
        return np.array([x1, x2])

    def _cut_off(self, energy, capacity, eta, charge, discharge):
        """Count a bound violation, then stop the energy at the bound (battery management)."""
        if energy < -PHYSICAL_TOL or energy > capacity + PHYSICAL_TOL:
            self._violation(max(-energy, energy - capacity))
        if energy < 0.0:
            discharge = max(0.0, discharge + energy * eta)   # the part that was not there
            energy = 0.0
        elif energy > capacity:
            charge = max(0.0, charge - (energy - capacity) / eta)
            energy = capacity
        return energy, charge, discharge

    def _violation(self, size: float) -> None:
        self.violations += 1
        self.worst_violation = max(self.worst_violation, size)

    @property
    def total_cost(self) -> float:
        """Return what the site paid over the run."""
        return float(np.sum(self.costs))


class NoisyForecast:
    """
    Show ``inner`` a noisy price forecast: rows ``j >= 1`` times ``1 + noise e``, ``e ~ N(0, 1)``.

    Parameters
    ----------
    inner : object
        A controller (``name``, ``reset()``, ``step(x, w)``).
    noise : float
        Relative standard deviation.
    seed : int
        Seed; :meth:`reset` restarts the noise sequence.

    """

    def __init__(self, inner, noise: float, seed: int):
        self.inner, self.noise, self.seed = inner, float(noise), int(seed)
        self.name = inner.name
        self.reset()

    def reset(self) -> None:
        """Restart the noise and reset the inner controller."""
        self._rng = np.random.default_rng([self.seed, 2])
        self.inner.reset()

    def step(self, x: np.ndarray, w: np.ndarray) -> Decision:
        """Perturb the forecast rows ``1..`` and ask ``inner``."""
        w = np.array(w, dtype=float)
        if self.noise > 0.0:
            # relative noise keeps a price's sign but for draws below -1 / noise: prices
            # may be negative, so nothing is clipped
            w[1:] = w[1:] * (1.0 + self.noise * self._rng.standard_normal(w[1:].shape))
        return self.inner.step(x, w)


class GuardedController:
    """
    Pass every command of ``inner`` through :func:`~pgmpc_ros.core.safety.safe_command`.

    Parameters
    ----------
    inner : object
        A controller.
    ocp : EconomicOCP
        The model.
    fallback : numpy.ndarray
        The safe command (grid only).
    models : sequence of callable
        Pessimistic dynamics the next state must also keep in bounds.

    """

    def __init__(self, inner, ocp: EconomicOCP, fallback: np.ndarray,
                 models: Sequence = ()):
        self.inner, self.ocp, self.fallback, self.models = inner, ocp, fallback, tuple(models)
        self.name = inner.name
        self.actions: Dict[str, int] = {}

    def reset(self) -> None:
        """Reset ``inner`` and the counts."""
        self.actions = {}
        self.inner.reset()

    def step(self, x: np.ndarray, w: np.ndarray) -> Decision:
        """Decide with ``inner``, then make the command safe."""
        decision = self.inner.step(x, w)
        u, report = safe_command(self.ocp, x, decision.u, np.asarray(w)[0], self.fallback,
                                 models=self.models)
        self.actions[report.action] = self.actions.get(report.action, 0) + 1
        level = SAFE if report.action in ('fallback', 'unsafe') else decision.level
        return replace(decision, u=u, level=level)

    @property
    def interventions(self) -> int:
        """Return how many commands were blended or replaced."""
        return sum(n for a, n in self.actions.items() if a not in ('passed', 'repaired'))


@dataclass(frozen=True)
class MismatchRun:
    """One controller on one plant: the real cost and what the safety layer did."""

    controller: str
    cost: float
    violations: int
    worst_violation: float
    interventions: int
    recentres: Optional[int]
    actions: Dict[str, int]
    levels: Dict[int, int]


def pessimistic_models(params: EnergyParams, margin: float, N: int) -> tuple:
    """Return the dynamics with ``eta2 - margin`` and ``min(1, eta2 + margin)``."""
    if margin <= 0.0:
        return ()
    low = energy_ocp(replace(params, eta2=max(1e-3, params.eta2 - margin)), N).f
    high = energy_ocp(replace(params, eta2=min(1.0, params.eta2 + margin)), N).f
    return (low, high)


def run_on_plant(name: str, scenario: Scenario, config: MismatchConfig,
                 backend: str = 'production',
                 progress: Optional[Callable[[int], None]] = None) -> MismatchRun:
    """Run controller ``name`` on the plant ``config`` describes (``progress(k)`` each step)."""
    ocp, params = scenario.ocp, scenario.params
    policy = scenario_policy(scenario)
    inner = scenario_controller(name, scenario, backend, policy=policy)
    # the policy observes w[0, 0], the realised price, which the forecast noise leaves alone
    observed = ObservingController(inner, policy)
    guarded = GuardedController(observed, ocp, grid_only_input(params),
                                pessimistic_models(params, config.eta2_margin, scenario.N))
    controller = on_forecast(NoisyForecast(guarded, config.price_noise, config.seed), scenario)
    plant = MismatchPlant(params, config.eta2_plant,
                          demand_profile(params, scenario.steps, config.demand_noise,
                                         config.seed))
    result = simulate(ocp, controller, scenario.x0, scenario.w, scenario.steps, plant=plant,
                      progress=progress)
    levels, counts = np.unique(result.levels, return_counts=True)
    return MismatchRun(controller=name, cost=plant.total_cost, violations=plant.violations,
                       worst_violation=plant.worst_violation,
                       interventions=guarded.interventions,
                       recentres=getattr(inner, 'recentre_count', None),
                       actions=dict(guarded.actions),
                       levels={int(a): int(b) for a, b in zip(levels, counts)})


def mismatch_table(scenario: Scenario, config: MismatchConfig,
                   controllers: Sequence[str] = MISMATCH_CONTROLLERS,
                   backend: str = 'production',
                   progress: Optional[Callable[[int], None]] = None) -> List[dict]:
    """
    Return one row per controller: nominal and mismatched cost and the violations.

    Parameters
    ----------
    scenario : Scenario
        Prices, initial state, horizon and terminal ingredients.
    config : MismatchConfig
        The mismatched plant; the nominal run uses :func:`nominal_config`.
    controllers : sequence of str
        Names for :func:`pgmpc_ros.energy.runs.scenario_controller`.
    backend : str
        Solver backend.
    progress : callable, optional
        Called with the step index after every closed-loop step of every run (two runs,
        nominal and mismatched, of ``scenario.steps`` steps per controller).

    Returns
    -------
    list of dict
        Rows with the keys :data:`COLUMNS` (``recentres`` is None for controllers without
        a terminal region), plus ``worst_violation`` and ``actions`` of the mismatched run.

    """
    rows = []
    for name in controllers:
        nominal = run_on_plant(name, scenario, nominal_config(config, scenario.params), backend,
                               progress)
        mismatched = run_on_plant(name, scenario, config, backend, progress)
        change = (100.0 * (mismatched.cost / nominal.cost - 1.0)
                  if abs(nominal.cost) > 1e-6 * max(1.0, abs(mismatched.cost))
                  else float('nan'))
        rows.append({'controller': name, 'nominal_cost': nominal.cost,
                     'mismatched_cost': mismatched.cost, 'change_pct': change,
                     'violations': mismatched.violations,
                     'nominal_violations': nominal.violations,
                     'interventions': mismatched.interventions,
                     'recentres': mismatched.recentres,
                     'worst_violation': mismatched.worst_violation,
                     'actions': mismatched.actions,
                     'levels': mismatched.levels})
    return rows


def format_mismatch_table(rows: Sequence[dict]) -> str:
    """Return the rows as a fixed-width text table."""
    header = (f'{"controller":<10} {"nominal cost":>13} {"mismatched":>12} {"change":>8} '
              f'{"violations":>10} {"interventions":>13} {"recentres":>9}')
    lines = [header, '-' * len(header)]
    for r in rows:
        rec = '-' if r['recentres'] is None else str(r['recentres'])
        change = 'n/a' if np.isnan(r['change_pct']) else f'{r["change_pct"]:+7.2f}%'
        lines.append(f'{r["controller"]:<10} {r["nominal_cost"]:13.1f} '
                     f'{r["mismatched_cost"]:12.1f} {change:>8} '
                     f'{r["violations"]:10d} {r["interventions"]:13d} {rec:>9}')
    return '\n'.join(lines)


def config_dict(config: MismatchConfig) -> dict:
    """Return the configuration as a plain dict (for JSON)."""
    return asdict(config)
