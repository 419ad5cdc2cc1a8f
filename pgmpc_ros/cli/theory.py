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
``python -m pgmpc_ros.cli.theory``: the sampled ``L`` of ``J_pi`` on a scenario's prices.

The guide is the scenario's (``p_bar_mode`` of ``--params-file``). The fixed rule is one
policy for every step. The trailing-quantile rule fixes its threshold ``p_bar(k)`` within
control step ``k``, so the cost-decrease inequality of the solve at step ``k`` uses ``J_pi``
of the rule with ``p_bar(k)`` at ``x0(N)`` and ``x_f``, states of step ``j = k + N``:

.. math::

    L = \max_{0 \le j \le k_{\max}} L_j, \qquad
    L_j \le B(j) = \max_{i \ge 0} \gamma^i c_{\bar p(j - N)}(p(j + i)),

with ``L_j`` the Lipschitz constant of that ``J_pi`` at step ``j`` (sampled by
:func:`~pgmpc_ros.core.theory.lipschitz_estimate` with ``policy_at``) and ``B(j)`` the
analytic bound of :func:`~pgmpc_ros.energy.lipschitz.rule_policy_lipschitz_bound` with that
threshold (``p_bar(0)`` for ``j < N``, where no terminal state lies). The thresholds are
those of the closed loop's own guide policy fed each step's realised price
(:func:`~pgmpc_ros.energy.runs.guide_by_step`).
"""

import sys

from pgmpc_ros.cli.args import (add_horizon_argument, add_prices_argument, make_parser,
                                scenario_from_args, usage_error, without_demand)
from pgmpc_ros.core.theory import (lipschitz_estimate, policy_approximation_error, tail_end,
                                   truncation_length)
from pgmpc_ros.energy.lipschitz import rule_policy_lipschitz_bound
from pgmpc_ros.energy.model import cost_shift
from pgmpc_ros.energy.runs import guide_by_step, guide_threshold
from pgmpc_ros.energy.scenario import ScenarioError

PROG = 'python -m pgmpc_ros.cli.theory'


def guide_line(scenario, thresholds, worst_step: int, horizon: int) -> str:
    """Return the line naming the guide and the thresholds (``thresholds[j]``: states of j)."""
    g = scenario.guide
    if g.mode == 'fixed':
        return f"guide: fixed p_bar={thresholds[0]:g} (the paper's rule)"
    solve_step = max(0, worst_step - horizon)
    return (f'guide: {g.mode} (window={g.window}, quantile={g.quantile:g}, '
            f'{len(scenario.history)} history prices): p_bar(k) in '
            f'[{min(thresholds):g}, {max(thresholds):g}] over steps '
            f'0..{max(0, len(thresholds) - 1 - horizon)}, worst pair at step {worst_step} '
            f'with p_bar({solve_step})={thresholds[worst_step]:g}')


def main(args=None) -> int:
    """Print the sampled ``L`` of ``J_pi`` on the scenario's prices (default: the embedded)."""
    parser = make_parser(PROG, 'Sampled Lipschitz constant of J_pi on a scenario.')
    parser.add_argument('--gamma', type=float, default=0.97)
    parser.add_argument('--pairs', type=int, default=400)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--steps', type=int, default=100)
    add_horizon_argument(parser)
    add_prices_argument(parser)
    try:
        ns = parser.parse_args(args)
        if (not (0.0 < ns.gamma < 1.0) or ns.pairs < 1 or ns.steps < 1
                or (ns.horizon is not None and ns.horizon < 1)):
            raise ScenarioError('need 0 < gamma < 1, pairs >= 1, steps >= 1, horizon >= 1')
        base = without_demand(scenario_from_args(ns), ns.prices, PROG)
    except ScenarioError as exc:
        return usage_error(PROG, exc)
    w = base.prices.reshape(-1, 1)
    N = base.ocp.N
    end = tail_end(w.shape[0], ns.steps, N, ns.gamma)
    k_max = min(ns.steps + N, w.shape[0] - 1)
    guides = guide_by_step(base, max(0, k_max - N))
    # the states of step j are the terminal states of the solve at step j - N
    by_state = [guides[max(0, j - N)] for j in range(k_max + 1)]
    thresholds = [guide_threshold(pi) for pi in by_state]
    est = lipschitz_estimate(base.ocp, by_state[0], w, n_pairs=ns.pairs, seed=ns.seed,
                             k_max=k_max, end=end, policy_at=by_state.__getitem__)
    bound = rule_policy_lipschitz_bound(base.params, w[:end, 0], ns.gamma, k_max, thresholds)
    print(f'gamma={ns.gamma} pairs={ns.pairs} seed={ns.seed} steps 0..{ns.steps + N}'
          f' K={truncation_length(ns.gamma)} end={end}')
    print(guide_line(base, thresholds, est.worst_step, N))
    print(f'L_sampled={est.L_sampled:.6f} (lower bound on L; at step {est.worst_step}, '
          f'x1={est.worst_x1.round(1).tolist()}, x2={est.worst_x2.round(1).tolist()})')
    print(f'analytic bound for the guide: L <= {bound:.6f}')
    print(f'd(tau={base.terminal.tau:g}, rho={base.terminal.rho:g}) from L_sampled = '
          f'{policy_approximation_error(est, base.terminal):.3f}')
    print(f'cost shift c = {cost_shift(base.params, float(w[:end, 0].min())):g} '
          '(l + c >= 0 on the input set; 0 without negative prices)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
