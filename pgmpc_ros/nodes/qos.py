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
  the value of the current step, and stale values are recognised by their stamp.
* Plan, centre, diagnostics and policy queries and answers are a stream: reliable, volatile,
  depth 10.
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
COMMAND_QOS = LATCHED_QOS
COST_QOS = LATCHED_QOS
PLAN_QOS = STREAM_QOS
X_F_QOS = STREAM_QOS
DIAGNOSTICS_QOS = STREAM_QOS
#: Policy queries and answers: a blocking round trip, so reliable, volatile, depth 10.
POLICY_QOS = STREAM_QOS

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
