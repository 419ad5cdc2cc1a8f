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
QoS profiles of the package's topics, one named constant per kind of traffic.

* ``/clock`` follows the ROS convention (``rclcpp::ClockQoS``, rclpy's time source):
  best effort, keep last 1. Losing a clock tick is harmless: the loop is driven by stamped
  data, not by the clock.
* State, price forecast and command carry the current value of a step: reliable and
  transient local with depth 1 ("latched"), so a node that starts or matches late still gets
  the value of the current step, and stale values are recognised by their stamp. The
  controllers publish commands with a deep history (:data:`COMMAND_DEPTH`): a bag recorder
  in another process may match the controller's publisher seconds after the loop started
  (discovery matches each pair of endpoints on its own; the plant's
  ``wait_for_subscribers`` only sees its own topics), and then still gets every command
  from step 0 on. The plant subscribes with depth 1 (:data:`COMMAND_READ_QOS`): it wants
  the newest only. The controllers subscribe to states and forecasts with a deeper
  history (:data:`INPUT_READ_QOS`): a garbage message published right after a valid one of
  the same step (another publisher, a fault) must not push the valid one out of the
  reader's queue before its callback runs; the node keeps each valid one by stamp.
* Plan, centre and diagnostics are a stream: reliable, volatile, depth 10.
* Policy queries and answers are reliable and transient local with a deep history
  (:data:`POLICY_DEPTH`): discovery matches each direction on its own, so a query or an
  answer can be published before the other side has matched; it is kept and delivered when
  it does (a policy node that starts late answers the queries still waiting, an asker that
  matches late gets its answer). Neither side waits for a match. Each asker keeps only the
  answers with its own query ids.
* The accumulated cost is latched like the state.
"""

from pgmpc_ros import interface
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


#: ``/clock``: as ROS's ClockQoS (best effort, keep last 1).
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)

#: Current value of a step (state, forecast, command, cost): reliable, latched, depth 1.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: A stream of records (plan, x_f, diagnostics): reliable, volatile, depth 10.
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)

STATE_QOS = LATCHED_QOS
FORECAST_QOS = LATCHED_QOS
#: How many states (forecasts) a controller's subscription queues before its callback runs.
INPUT_READ_DEPTH = 10
#: The controllers' subscriptions to states and forecasts: latched, depth
#: :data:`INPUT_READ_DEPTH` (a late joiner still gets the newest only: the writer keeps 1).
INPUT_READ_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=INPUT_READ_DEPTH,
                            reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: How many commands a controller keeps for subscriptions that match late.
COMMAND_DEPTH = 1000
#: Commands as the controllers publish them: reliable, transient local, the last
#: :data:`COMMAND_DEPTH` (a recorder matched late gets them; measured: up to 694 commands
#: lost at the start of a 2000-step run of three processes with depth 1).
COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=COMMAND_DEPTH,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: The plant's subscription to commands: latched, depth 1 (the newest; stale ones it ignores).
COMMAND_READ_QOS = LATCHED_QOS
COST_QOS = LATCHED_QOS
PLAN_QOS = STREAM_QOS
X_F_QOS = STREAM_QOS
DIAGNOSTICS_QOS = STREAM_QOS
#: How many policy queries and answers are kept for subscriptions that match late.
POLICY_DEPTH = 100
#: Policy queries and answers: reliable, transient local, the last :data:`POLICY_DEPTH`.
POLICY_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=POLICY_DEPTH,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: The QoS each topic of :mod:`pgmpc_ros.interface` is published with.
TOPIC_QOS = {
    interface.CLOCK: CLOCK_QOS,
    interface.STATE: STATE_QOS,
    interface.PRICE_FORECAST: FORECAST_QOS,
    interface.COMMAND: COMMAND_QOS,
    interface.PLAN: PLAN_QOS,
    interface.X_F: X_F_QOS,
    interface.DIAGNOSTICS: DIAGNOSTICS_QOS,
    interface.POLICY_QUERY: POLICY_QOS,
    interface.POLICY_ANSWER: POLICY_QOS,
    interface.PLANT_COST: COST_QOS,
}
