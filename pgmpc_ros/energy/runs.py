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
Build the paper's four controllers for a scenario and run them.

Names: ``optimum`` (full-horizon program), ``pgmpc``, ``mpc`` (standard economic MPC) and
``policy`` (the rule-based guiding policy).
"""

from typing import Callable, Dict, List, Optional, Sequence

from pgmpc_ros.core.closed_loop import ClosedLoopResult, full_horizon_optimum, simulate
from pgmpc_ros.core.pgmpc import PolicyController, PolicyGuidedMPC, StandardMPC
from pgmpc_ros.core.problem import EconomicOCP, TerminalIngredients
from pgmpc_ros.energy.forecast import OnForecast
from pgmpc_ros.energy.model import EnergyParams, grid_only_input, RulePolicy
from pgmpc_ros.energy.policies import make_policy, observe_price, ObservingController
from pgmpc_ros.energy.scenario import Scenario
from pgmpc_ros.solvers.factory import make_solver, optimum_solver

CONTROLLERS = ('optimum', 'pgmpc', 'mpc', 'policy')


def energy_controller(name: str, ocp: EconomicOCP, params: EnergyParams,
                      terminal: TerminalIngredients, policy=None, backend: str = 'production',
                      time_limit: Optional[float] = None):
    """
    Return the closed-loop controller ``name`` (``pgmpc``, ``mpc`` or ``policy``).

    Parameters
    ----------
    name : str
        Controller name.
    ocp : EconomicOCP
        The energy problem.
    params : EnergyParams
        Its model numbers (the rule policy's and the safe grid-only input's).
    terminal : TerminalIngredients
        ``tau`` and ``rho`` of PG-MPC.
    policy : callable, optional
        The guiding policy; the rule policy of ``params`` by default.
    backend : str
        Solver backend (see :func:`pgmpc_ros.solvers.factory.make_solver`).
    time_limit : float or None
        Per-solve time budget in seconds.

    Returns
    -------
    object
        The controller.

    """
    policy = policy or RulePolicy(params)

    def safe_input(x, w_k):
        return grid_only_input(params, w_k)
    if name == 'pgmpc':
        solver = make_solver(ocp, terminal, backend, time_limit)
        return PolicyGuidedMPC(ocp, policy, solver, terminal, safe_input=safe_input)
    if name == 'mpc':
        return StandardMPC(ocp, make_solver(ocp, None, backend, time_limit), policy,
                           safe_input=safe_input)
    if name == 'policy':
        return PolicyController(policy)
    raise ValueError(f'unknown controller {name!r}; choose from {", ".join(CONTROLLERS)}')


def scenario_controller(name: str, scenario: Scenario, backend: str = 'production',
                        policy=None, time_limit: Optional[float] = None):
    """Return :func:`energy_controller` for the problem and terminal data of ``scenario``."""
    return energy_controller(name, scenario.ocp, scenario.params, scenario.terminal, policy,
                             backend, time_limit)


def on_forecast(controller, scenario: Scenario):
    """
    Return ``controller`` planning on what ``scenario.forecast`` lets it know.

    ``perfect``: the controller itself (it sees the realised window). ``day_ahead``:
    :class:`~pgmpc_ros.energy.forecast.OnForecast`, the outermost wrapper of a closed loop's
    controller (it replaces the window every inner wrapper sees). The current step's price
    is known in either mode, so the policy alone, which looks at it only, runs alike.
    """
    if scenario.forecast == 'perfect':
        return controller
    return OnForecast(controller, scenario.forecaster())


def scenario_policy(scenario: Scenario):
    """
    Return the guide policy of ``scenario``: the one place a command builds it.

    ``scenario.guide`` (the site's ``p_bar_mode``, ``p_bar_window``, ``p_bar_quantile``),
    its price record started from ``scenario.history``.
    """
    g = scenario.guide
    return make_policy(scenario.params, g.mode, g.window, g.quantile, scenario.history)


def guide_by_step(scenario: Scenario, k_max: int) -> List[Callable]:
    r"""
    Return the guide policy in force at each step ``k = 0..k_max`` of ``scenario``.

    The policy of :func:`scenario_policy`, told the realised prices ``p(0), ..., p(k)`` as
    the closed loop tells it (:func:`~pgmpc_ros.energy.policies.observe_price` before each
    step): entry ``k`` is the rule ``pi_k`` that step ``k``'s rollout, centre update and
    candidate use (the trailing guide's ``rule`` of that step, with no copy of its price
    record). For the trailing guide its threshold is

    .. math::

        \bar p(k) = Q_q\{p(j) : k - W < j \le k\}

    over the scenario's ``history`` followed by ``p(0..k)``; for the fixed guide every
    entry is the paper's rule.

    Parameters
    ----------
    scenario : Scenario
        Gives the guide, its price record and the realised prices.
    k_max : int
        Last step, ``< scenario.prices.size``.

    Returns
    -------
    list
        ``k_max + 1`` policies.

    """
    policy = scenario_policy(scenario)
    by_step = []
    for k in range(k_max + 1):
        observe_price(policy, scenario.prices[k:k + 1])
        by_step.append(getattr(policy, 'rule', policy))
    return by_step


def guide_threshold(policy) -> float:
    """Return the threshold ``p_bar`` a rule guide (fixed or trailing) uses at its step."""
    p_bar = getattr(policy, 'p_bar', None)
    return float(policy.params.p_bar if p_bar is None else p_bar)


def guided_controller(name: str, scenario: Scenario, backend: str = 'production'):
    """
    Return the closed-loop controller ``name`` of ``scenario``, guided by ``scenario.guide``.

    The policy is :func:`scenario_policy`; one with a price record observes each step's
    realised price before the controller decides
    (:class:`~pgmpc_ros.energy.policies.ObservingController`), and the controller plans on
    the scenario's forecast (:func:`on_forecast`).
    """
    policy = scenario_policy(scenario)
    return on_forecast(ObservingController(
        scenario_controller(name, scenario, backend, policy=policy), policy), scenario)


def run(name: str, scenario: Scenario, backend: str = 'production',
        progress: Optional[Callable[[int], None]] = None) -> ClosedLoopResult:
    """Run controller ``name`` on ``scenario`` (``optimum`` solves the whole episode once)."""
    if name == 'optimum':
        return full_horizon_optimum(scenario.ocp, scenario.x0, scenario.w, scenario.steps,
                                    optimum_solver)
    controller = guided_controller(name, scenario, backend)
    return simulate(scenario.ocp, controller, scenario.x0, scenario.w, scenario.steps,
                    progress=progress)


def run_all(scenario: Scenario, names: Sequence[str] = CONTROLLERS,
            backend: str = 'production') -> Dict[str, ClosedLoopResult]:
    """Run each named controller on ``scenario``."""
    return {name: run(name, scenario, backend) for name in names}
