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

"""Sites in namespaces: each site's nodes meet only each other, on the site's own clock."""

import numpy as np
from pgmpc_ros import interface
from pgmpc_ros.cli.bench import site_scenarios
from pgmpc_ros.cli.fleet import run_fleet, site_namespace
from pgmpc_ros.core.closed_loop import simulate
from pgmpc_ros.energy.runs import scenario_controller
import pytest


def test_node_topic_is_relative_except_clock_and_diagnostics():
    assert interface.node_topic(interface.STATE) == 'plant/state'
    assert interface.node_topic(interface.COMMAND) == 'pgmpc/command'
    assert interface.node_topic(interface.CLOCK) == '/clock'
    assert interface.node_topic(interface.DIAGNOSTICS) == '/diagnostics'


def test_three_sites_run_their_own_closed_loops():
    scenarios = site_scenarios(3, 12)
    # different sites, different loops: a site reading another's state would show
    assert len({float(sc.x0[0]) for sc in scenarios}) == 3
    res = run_fleet(scenarios)
    assert res['done'] and res['missed'] == 0 and res['rejected'] == 0
    runs = zip(scenarios, res['states'], res['inputs'])
    for i, (scenario, states, inputs) in enumerate(runs):
        core = simulate(scenario.ocp, scenario_controller('pgmpc', scenario), scenario.x0,
                        scenario.w, scenario.steps)
        np.testing.assert_array_equal(states, core.states, err_msg=f'site {i}')
        np.testing.assert_array_equal(inputs, core.inputs, err_msg=f'site {i}')
        assert res['cost'][i] == pytest.approx(core.total_cost, rel=1e-12, abs=1e-9)
    topics = set(res['topics'])
    for i in range(3):
        ns = site_namespace(i)
        for topic in (interface.STATE, interface.PRICE_FORECAST, interface.COMMAND,
                      interface.PLAN, interface.X_F, interface.PLANT_COST, '/clock'):
            assert ns + topic in topics
    # nothing of a site is left in the root namespace but the shared diagnostics
    assert interface.STATE not in topics and interface.CLOCK not in topics
    assert interface.DIAGNOSTICS in topics
    assert 0.0 < res['per_site_ms'] == pytest.approx(res['period_ms'] / 3)


def test_sites_must_have_the_same_length():
    with pytest.raises(ValueError, match='same number of steps'):
        run_fleet(site_scenarios(1, 4) + site_scenarios(1, 5))


def test_status_names_the_site(ros_context):
    from pgmpc_ros.nodes.pgmpc_node import PgmpcNode
    root = PgmpcNode(context=ros_context)
    site = PgmpcNode(context=ros_context, namespace=site_namespace(4))
    try:
        assert root.diagnostic_name == 'pgmpc_node: controller'
        assert site.diagnostic_name == 'site_004/pgmpc_node: controller'
    finally:
        root.destroy_node()
        site.destroy_node()
