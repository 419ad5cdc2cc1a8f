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
pgmpc_node as a managed node, driven through its lifecycle services from a client node.

The client is an ordinary node in the same :class:`InProcessLoop`: it calls
``/pgmpc_node/get_state`` and ``/pgmpc_node/change_state`` (``lifecycle_msgs``) as a
lifecycle manager would, and the loop's executor serves both sides.
"""

from diagnostic_msgs.msg import DiagnosticStatus
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
import numpy as np
from pgmpc_ros import interface
from pgmpc_ros.core.policy import load_policy
from pgmpc_ros.energy.runs import energy_controller
from pgmpc_ros.nodes import conversions as conv
from pgmpc_ros.nodes.in_process import InProcessLoop
from pgmpc_ros.nodes.pgmpc_node import DEFAULT_POLICY_CLASS, PgmpcNode
from pgmpc_ros.nodes.plant_sim_node import PlantSimNode
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from ros_helpers import DT, Probe


class LifecycleClient(Node):
    """Call a lifecycle node's get_state and change_state services, as a manager does."""

    def __init__(self, target: str = 'pgmpc_node', **kwargs):
        super().__init__('lifecycle_client', **kwargs)
        self._get = self.create_client(GetState, f'/{target}/get_state')
        self._change = self.create_client(ChangeState, f'/{target}/change_state')

    def call(self, loop, client, request):
        """Call ``client`` with ``request``, spinning ``loop`` until the answer is in."""
        assert client.wait_for_service(timeout_sec=5.0), client.srv_name
        future = client.call_async(request)
        loop.executor.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.done(), f'no answer from {client.srv_name}'
        return future.result()

    def state(self, loop) -> str:
        """Return the label of the node's current lifecycle state."""
        return self.call(loop, self._get, GetState.Request()).current_state.label

    def change(self, loop, transition_id: int) -> bool:
        """Ask for a transition; return whether it succeeded."""
        request = ChangeState.Request(transition=Transition(id=transition_id))
        return self.call(loop, self._change, request).success


def command_steps(probe) -> list:
    """Return the steps of the commands the probe received."""
    return [conv.step_of(m, DT) for m in probe.commands]


def test_deactivate_stops_the_commands_and_activate_restarts_them_re_centred(ros_isolated):
    steps = 60
    with InProcessLoop(discovery='OFF') as loop:
        pgmpc = loop.node(PgmpcNode, parameters={'use_sim_time': True})
        probe = loop.node(Probe)
        client = loop.node(LifecycleClient)
        assert client.state(loop) == 'active'
        plant = loop.node(PlantSimNode, parameters={'steps': steps, 'command_timeout': 0.8})
        assert loop.spin_until(lambda: plant.k >= 3, timeout_s=30.0)
        assert client.change(loop, Transition.TRANSITION_DEACTIVATE)
        assert client.state(loop) == 'inactive' and not pgmpc.active
        off = plant.k
        assert off < steps - 10, 'the plant ran on before the deactivation'
        assert loop.spin_until(lambda: plant.k >= off + 3, timeout_s=30.0)
        waiting = plant.k                   # the step whose command the plant waits for
        assert client.change(loop, Transition.TRANSITION_ACTIVATE)
        assert client.state(loop) == 'active'
        assert loop.run([plant], timeout_s=60.0).done
        loop.settle(0.2)
    run, commanded = plant.result(), command_steps(probe)
    before = [k for k in commanded if k < off]
    on = min(k for k in commanded if k >= off)
    # inactive: no command; the plant applied grid-only at each step on its timeout
    assert before == list(range(off)) and on == waiting
    assert run.missed == on - off >= 3
    np.testing.assert_array_equal(run.inputs[off:on], np.tile(plant.grid_only, (on - off, 1)))
    # the deactivation was said on /diagnostics at once, a WARN naming the last step
    inactive = [(level, v) for level, _, v in _controller_heartbeats(probe)
                if v['lifecycle_state'] == 'inactive']
    assert inactive and inactive[0][0] == DiagnosticStatus.WARN
    assert inactive[0][1]['last_step'] == str(off - 1)
    # active again: acted at once on the held state, then a command for every step
    assert [k for k in commanded if k >= off] == list(range(on, steps))
    # ... re-centred: the first command is a fresh controller's from that state and forecast
    fresh = energy_controller('pgmpc', pgmpc.ocp, pgmpc.params, pgmpc.terminal,
                              load_policy(DEFAULT_POLICY_CLASS, params=pgmpc.params),
                              'production', None)
    w = plant.prices[on:on + pgmpc.ocp.N + 1].reshape(-1, 1)
    decision = fresh.step(run.states[on], w)
    np.testing.assert_allclose(run.inputs[on], decision.u, rtol=1e-6, atol=1e-6)
    x_f = {conv.step_of(m, DT): conv.vector_of(m) for m in probe.x_f}
    np.testing.assert_allclose(x_f[on], decision.x_f, rtol=1e-6, atol=1e-6)
    assert pgmpc.controller_resets == 1


def _controller_heartbeats(probe) -> list:
    return [(m.status[0].level, m.status[0].message, conv.diagnostic_values(m))
            for m in probe.heartbeats if m.status[0].name == 'pgmpc_node: controller']


def test_inactive_is_a_warn_on_diagnostics(ros_isolated):
    with InProcessLoop(discovery='OFF') as loop:
        loop.node(PgmpcNode, parameters={'use_sim_time': True})
        probe = loop.node(Probe)
        client = loop.node(LifecycleClient)
        assert loop.spin_until(lambda: _controller_heartbeats(probe), timeout_s=5.0)
        assert client.change(loop, Transition.TRANSITION_DEACTIVATE)
        loop.settle(0.3)
    first, last = _controller_heartbeats(probe)[0], _controller_heartbeats(probe)[-1]
    assert first[0] == DiagnosticStatus.OK and first[2]['lifecycle_state'] == 'active'
    assert last[0] == DiagnosticStatus.WARN and last[2]['lifecycle_state'] == 'inactive'
    assert 'inactive' in last[1]


def test_without_autostart_it_waits_unconfigured_for_the_services(ros_isolated):
    with InProcessLoop(discovery='OFF') as loop:
        pgmpc = loop.node(PgmpcNode, parameters={'use_sim_time': True, 'autostart': False})
        probe = loop.node(Probe)
        client = loop.node(LifecycleClient)
        assert client.state(loop) == 'unconfigured' and not pgmpc.configured
        assert pgmpc.count_publishers(interface.COMMAND) == 0
        # a manager may set the runtime parameters before configure, which reads them
        assert pgmpc.set_parameters([Parameter('tau', value=1000.0)])[0].successful
        assert client.change(loop, Transition.TRANSITION_CONFIGURE)
        assert client.state(loop) == 'inactive' and pgmpc.terminal.tau == 1000.0
        assert pgmpc.count_publishers(interface.COMMAND) == 1
        assert client.change(loop, Transition.TRANSITION_ACTIVATE)
        plant = loop.node(PlantSimNode, parameters={'steps': 4, 'command_timeout': 30.0})
        assert loop.run([plant], timeout_s=60.0).done
        # cleanup destroys what configure built; configure builds it again
        assert client.change(loop, Transition.TRANSITION_DEACTIVATE)
        assert client.change(loop, Transition.TRANSITION_CLEANUP)
        assert client.state(loop) == 'unconfigured'
        assert pgmpc.count_publishers(interface.COMMAND) == 0
        assert client.change(loop, Transition.TRANSITION_CONFIGURE)
        assert client.change(loop, Transition.TRANSITION_ACTIVATE)
        assert client.state(loop) == 'active' and pgmpc.count_publishers(interface.COMMAND) == 1
        assert client.change(loop, Transition.TRANSITION_ACTIVE_SHUTDOWN)
        assert client.state(loop) == 'finalized'
        assert pgmpc.count_publishers(interface.COMMAND) == 0
        loop.settle(0.1)
    assert plant.result().missed == 0 and command_steps(probe) == [0, 1, 2, 3]


@pytest.mark.parametrize('autostart', [False, True])
def test_a_bad_parameter_fails_configure(ros_isolated, autostart):
    """Without autostart the transition fails and it stays unconfigured; with it, it raises."""
    from pgmpc_ros.nodes.parameters import NodeConfigError
    with InProcessLoop(discovery='OFF') as loop:
        parameters = {'controller': 'nope', 'autostart': autostart}
        if autostart:
            with pytest.raises(NodeConfigError, match='controller'):
                loop.node(PgmpcNode, parameters=parameters)
            return
        pgmpc = loop.node(PgmpcNode, parameters=parameters)
        client = loop.node(LifecycleClient)
        assert not client.change(loop, Transition.TRANSITION_CONFIGURE)
        assert client.state(loop) == 'unconfigured'
        assert 'controller' in str(pgmpc.config_error)
