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
The plant checks every command, applies grid-only instead of a bad one, and keeps lockstep.

Each test has its own Context with DDS discovery OFF (fixture ``ros_context``).
"""

import math

import numpy as np
from pgmpc_ros import interface
from pgmpc_ros.energy.model import energy_ocp, EnergyParams, grid_only_input
from pgmpc_ros.energy.price_profile import default_prices
from pgmpc_ros.nodes import conversions as conv
from pgmpc_ros.nodes import plant_sim_node, qos
from pgmpc_ros.nodes.in_process import InProcessLoop
from pgmpc_ros.nodes.plant_sim_node import PlantSimNode
from rclpy.node import Node
from rclpy.serialization import serialize_message
from ros_helpers import DT
from sensor_msgs.msg import JointState

GRID = grid_only_input(EnergyParams())
PRICES = default_prices()


def expected_cost(inputs, x0):
    """Return the plant's total for ``inputs`` from ``x0``, summed as the core sums it."""
    ocp = energy_ocp()
    x, costs = np.array(x0, float), []
    for k, u in enumerate(inputs):
        costs.append(float(ocp.l(x, u, PRICES[k:k + 1])))
        x = ocp.f(x, u, PRICES[k:k + 1])
    return float(np.array(costs).sum()), x


def plant_and_commander(loop, **values):
    """Add a plant with ``values`` and a commander to ``loop``; return the plant, publisher."""
    plant = loop.node(PlantSimNode, parameters={'wait_for_controller': False, **values})
    sender = loop.node(Node, 'commander')
    return plant, sender.create_publisher(JointState, interface.COMMAND, qos.COMMAND_QOS)


def test_plant_rejects_bad_commands_and_applies_grid_only(ros_isolated):
    x0 = [10.0, 16800.0]
    valid = np.array([30.0, 0.0, 0.0, 5.0, 5.0])
    commands = [
        ('names', [40.0, 0.0, 0.0, 0.0, 0.0]),       # u1 twice, no u5
        ('names', [40.0, 0.0, 0.0, 0.0]),            # four values: no u5
        ('finite', [40.0, float('nan'), 0.0, 0.0, 0.0]),
        ('bounds', [40.0, -5.0, 0.0, 0.0, 0.0]),     # demand met, u2 < 0
        ('balance', [30.0, 0.0, 0.0, 0.0, 0.0]),
        ('', valid),
        ('state', [0.0, 0.0, 0.0, 40.0, 0.0]),   # draws more than the small battery holds
    ]
    with InProcessLoop(discovery='OFF') as loop:
        plant, pub = plant_and_commander(loop, steps=7, x0=x0, command_timeout=30.0)
        assert loop.spin_until(lambda: pub.get_subscription_count() > 0, 10.0)
        for k, (_, u) in enumerate(commands):
            if k == 1:
                # A command stamped for another step is ignored, not applied.
                pub.publish(conv.command_msg(valid, conv.stamp_of_step(3, DT)))
                loop.spin_until(lambda: plant.stale > 0, 10.0)
                assert plant.k == 1
                # So are bytes that are no JointState (the subscription is raw).
                pub.publish(serialize_message(conv.command_msg(valid,
                                                               conv.stamp_of_step(1, DT)))[:30])
                loop.spin_until(lambda: plant.stale > 1, 10.0)
                assert plant.k == 1
            msg = conv.command_msg(np.array(u), conv.stamp_of_step(k, DT))
            if k == 0:
                msg.name = ['u1', 'u1', 'u2', 'u3', 'u4']
            elif k == 1:
                msg.name = msg.name[:4]
            pub.publish(msg)
            assert loop.spin_until(lambda: plant.k == k + 1, 10.0), f'step {k} stuck'
    run = plant.result()
    assert plant.done and run.missed == 0 and run.stale == 2
    assert run.rejected == {'names': 2, 'size': 0, 'finite': 1, 'bounds': 1, 'balance': 1,
                            'state': 1}
    applied = [valid if kind == '' else GRID for kind, _ in commands]
    np.testing.assert_array_equal(run.inputs, np.array(applied))
    total, x_end = expected_cost(applied, x0)
    assert run.total_cost == total
    np.testing.assert_array_equal(run.states[-1], x_end)
    assert np.all(run.states >= 0.0)


def test_free_running_plant_keeps_the_last_valid_command_of_a_step(ros_isolated):
    """Free-running: a rejected command after a valid one of the same step does not replace it."""
    valid = np.array([10.0, 0.0, 50.0, 30.0, 0.0])
    with InProcessLoop(discovery='OFF') as loop:
        plant, pub = plant_and_commander(loop, steps=2, lockstep=False, command_timeout=1.0)
        assert loop.spin_until(lambda: pub.get_subscription_count() > 0, 10.0)
        stamp = conv.stamp_of_step(0, DT)
        pub.publish(conv.command_msg(valid, stamp))
        # (the command topic keeps one message: let the plant take the first one)
        assert loop.spin_until(lambda: plant._pending is not None, 5.0, 0.01)
        pub.publish(conv.command_msg(np.array([40.0, 0.0, 0.0, 0.0]), stamp))   # names
        assert loop.spin_until(lambda: plant.k == 1, 10.0)
        # Step 1: only a rejected command: grid-only.
        pub.publish(conv.command_msg(np.array([30.0, 0.0, 0.0, 0.0, 0.0]),      # balance
                                     conv.stamp_of_step(1, DT)))
        assert loop.spin_until(lambda: plant.done, 10.0)
    run = plant.result()
    assert run.rejected['names'] == 1 and run.rejected['balance'] == 1 and run.missed == 0
    np.testing.assert_array_equal(run.inputs, np.array([valid, GRID]))


def test_lockstep_timeout_counts_missed_steps(ros_isolated):
    taken = []
    with InProcessLoop(discovery='OFF') as loop:
        plant = loop.node(PlantSimNode, parameters={
            'steps': 3, 'command_timeout': 0.1, 'wait_for_controller': False})
        assert not plant.finished.done()
        # The future ends the spin once the last step is taken (the demo's loop).
        assert loop.run([plant], timeout_s=10.0, on_step=taken.append).done
        assert plant.finished.done()
    assert plant.finished.result() == 3 and taken == [0, 1, 2]
    run = plant.result()
    assert run.missed == 3
    np.testing.assert_array_equal(run.inputs, np.tile(GRID, (3, 1)))
    assert math.isclose(run.total_cost, 40.0 * float(np.sum(PRICES[:3])), rel_tol=1e-12)


def test_plant_waits_for_a_controller_before_counting(ros_isolated):
    with InProcessLoop(discovery='OFF') as loop:
        plant = loop.node(PlantSimNode, parameters={'steps': 3, 'command_timeout': 0.05})
        loop.settle(0.5)
    assert plant.k == 0 and plant.missed == 0 and not plant.done
    assert not plant.finished.done()


def test_plant_waits_for_subscribers_before_the_first_step(ros_isolated):
    """With wait_for_subscribers the first subscribers get every step from step 0 on."""
    received = [[], []]
    with InProcessLoop(discovery='OFF') as loop:
        plant = loop.node(PlantSimNode, parameters={
            'steps': 3, 'command_timeout': 0.05, 'wait_for_controller': False,
            'wait_for_subscribers': 2})
        for i in range(2):
            loop.settle(0.3)
            # not started: no step published, no deadline counted
            assert not plant.started and plant.k == 0 and plant.missed == 0
            node = Node(f'listener_{i}', context=loop.context)
            node.create_subscription(JointState, interface.STATE,
                                     lambda msg, i=i: received[i].append(conv.step_of(msg, DT)),
                                     qos.STATE_QOS)
            loop.add(node)
        assert loop.run([plant], timeout_s=10.0).done
        assert loop.spin_until(lambda: all(len(r) == 4 for r in received), 5.0)
    assert plant.started and plant.missed == 3
    assert received == [[0, 1, 2, 3], [0, 1, 2, 3]]


def test_plant_main_exits_zero_with_total_cost_last(ros_isolated, capfd):
    status = plant_sim_node.main(['plant_sim_node', '--ros-args', '-p', 'steps:=2',
                                  '-p', 'command_timeout:=0.05',
                                  '-p', 'wait_for_controller:=false'])
    assert status == 0
    lines = [ln for ln in capfd.readouterr().err.splitlines() if ln.strip()]
    assert 'total_cost=' in lines[-1]
    value = float(lines[-1].split('total_cost=')[1].split()[0])
    assert value == float(np.array([40.0 * PRICES[0], 40.0 * PRICES[1]]).sum())


def test_plant_main_bad_parameter_is_one_line_and_exit_2(ros_isolated, capfd, tmp_path):
    for extra in (['-p', 'steps:=0'], ['-p', f'price_csv:={tmp_path / "missing.csv"}'],
                  ['-p', 'x0:=[-1.0, 5.0]'], ['-p', 'steps:=5000']):
        status = plant_sim_node.main(['plant_sim_node', '--ros-args'] + extra)
        err = capfd.readouterr().err.strip().splitlines()
        assert status == 2, extra
        assert len(err) == 1 and err[0].startswith('plant_sim_node: error:'), err


def test_plant_refuses_a_demand_the_grid_alone_cannot_meet(ros_isolated, capfd, tmp_path):
    path = tmp_path / 'demand.csv'
    path.write_text('timestamp,price,demand\n' + ''.join(
        f'2023-03-01T{k // 2:02d}:{30 * (k % 2):02d}:00Z,1.5,{30.0 + 100.0 * (k == 5)}\n'
        for k in range(48)))
    status = plant_sim_node.main(['plant_sim_node', '--ros-args', '-p', f'price_csv:={path}',
                                  '-p', 'steps:=4', '-p', 'horizon:=4'])
    err = capfd.readouterr().err.strip().splitlines()
    assert status == 2
    assert len(err) == 1 and str(path) in err[0]
    assert 'demand 130.0 of step 5 is outside [0, u_max = 100]' in err[0]
