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

"""The fault harness of the ROS tests: its audit and its faulty plant."""

from fault_harness import audit, command_violation, nothing, run_loop
import numpy as np
from pgmpc_ros.energy.model import energy_ocp, EnergyParams


def test_command_violation_counts_every_kind_of_broken_command():
    ocp = energy_ocp(EnergyParams())
    x, w_k = np.array([1200.0, 6720.0]), np.array([1.0])
    good = np.array([40.0, 0.0, 0.0, 0.0, 0.0])
    assert command_violation(ocp, x, good, w_k) == 0.0
    assert command_violation(ocp, x, good + [1e-6, 0, 0, 0, 0], w_k) > 0.0   # balance
    assert command_violation(ocp, x, [40.0, -1e-12, 0, 0, 0], w_k) > 0.0     # bound
    assert command_violation(ocp, x, [np.nan, 0, 0, 0, 0], w_k) == float('inf')
    assert command_violation(ocp, x, [40.0, 0, 0], w_k) == float('inf')
    empty = np.array([0.0, 6720.0])
    assert command_violation(ocp, empty, [0.0, 0, 0, 40.0, 0], w_k) > 0.0    # x1 < 0


def test_faulty_plant_replaces_only_the_chosen_steps(ros_isolated, tmp_path):
    loop = run_loop(tmp_path / 'bag', 4, faults={2: nothing},
                    plant={'command_timeout': 1.5})
    assert loop.plant.injected == [2]
    assert loop.run.missed == 1 and loop.pgmpc.steps_done == 3
    figures = audit(loop, 4)
    assert figures['commands'] == 3 and figures['violating'] == 0
