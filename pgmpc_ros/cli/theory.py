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
control step ``k``, so step ``k``'s cost-decrease inequality uses ``J_pi`` of the rule with
``p_bar(k)`` over the whole tail, and

.. math::

    L = \max_{0 \le k \le k_{\max}} L_k, \qquad
    L_k \le B(k) = \max_{j \ge 0} \gamma^j c_{\bar p(k)}(p(k + j)),

with ``L_k`` the Lipschitz constant of that ``J_pi`` at step ``k`` (sampled by
:func:`~pgmpc_ros.core.theory.lipschitz_estimate` with ``policy_at``) and ``B(k)`` the
analytic bound of :func:`~pgmpc_ros.energy.lipschitz.rule_policy_lipschitz_bound` with the
threshold of step ``k``. The thresholds are those of the closed loop's own guide policy fed
each step's realised price (:func:`~pgmpc_ros.energy.runs.guide_by_step`).
"""

import sys

from pgmpc_ros.cli.args import (add_prices_argument, make_parser, scenario_from_args,
                                usage_error, without_demand)
from pgmpc_ros.core.theory import (lipschitz_estimate, policy_approximation_error, tail_end,
                                   truncation_length)
from pgmpc_ros.energy.lipschitz import rule_policy_lipschitz_bound
from pgmpc_ros.energy.model import cost_shift
from pgmpc_ros.energy.runs import guide_by_step, guide_threshold
from pgmpc_ros.energy.scenario import ScenarioError

PROG = 'python -m pgmpc_ros.cli.theory'


def guide_line(scenario, thresholds, worst_step: int) -> str:
    """Return the line that names the guide and the thresholds ``p_bar(k)`` it used."""
    g = scenario.guide
    if g.mode == 'fixed':
        return f"guide: fixed p_bar={thresholds[0]:g} (the paper's rule)"
    return (f'guide: {g.mode} (window={g.window}, quantile={g.quantile:g}, '
            f'{len(scenario.history)} history prices): p_bar(k) in '
            f'[{min(thresholds):g}, {max(thresholds):g}] over steps 0..{len(thresholds) - 1},'
            f' p_bar({worst_step})={thresholds[worst_step]:g}')


def main(args=None) -> int:
    """Print the sampled ``L`` of ``J_pi`` on the scenario's prices (default: the embedded)."""
    parser = make_parser(PROG, 'Sampled Lipschitz constant of J_pi on a scenario.')
    parser.add_argument('--gamma', type=float, default=0.97)
    parser.add_argument('--pairs', type=int, default=400)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--steps', type=int, default=100)
    parser.add_argument('--horizon', type=int, default=24)
    add_prices_argument(parser)
    try:
        ns = parser.parse_args(args)
        if not (0.0 < ns.gamma < 1.0) or ns.pairs < 1 or ns.steps < 1 or ns.horizon < 1:
            raise ScenarioError('need 0 < gamma < 1, pairs >= 1, steps >= 1, horizon >= 1')
        base = without_demand(scenario_from_args(ns), ns.prices, PROG)
    except ScenarioError as exc:
        return usage_error(PROG, exc)
    w = base.prices.reshape(-1, 1)
    end = tail_end(w.shape[0], ns.steps, ns.horizon, ns.gamma)
    k_max = min(ns.steps + ns.horizon, w.shape[0] - 1)
    guides = guide_by_step(base, k_max)
    thresholds = [guide_threshold(pi) for pi in guides]
    est = lipschitz_estimate(base.ocp, guides[0], w, n_pairs=ns.pairs, seed=ns.seed,
                             k_max=k_max, end=end, policy_at=guides.__getitem__)
    bound = rule_policy_lipschitz_bound(base.params, w[:end, 0], ns.gamma, k_max, thresholds)
    print(f'gamma={ns.gamma} pairs={ns.pairs} seed={ns.seed} steps 0..{ns.steps + ns.horizon}'
          f' K={truncation_length(ns.gamma)} end={end}')
    print(guide_line(base, thresholds, est.worst_step))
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
