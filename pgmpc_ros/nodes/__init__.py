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
The ROS 2 nodes of pgmpc_ros: thin adapters between topics and the core.

Namespaces and many sites
-------------------------
Every node creates its topics with relative names, so a node namespace puts a site's
topics under it (``-r __ns:=/site_001``: ``/site_001/plant/state``). Two names stay global:
``/diagnostics`` (the aggregator's input; each status is named after its node) and
``/clock``; for one sim clock per site remap it in every node of the site
(``-r /clock:=clock``). The sections of ``config/pgmpc.yaml`` are keyed ``/**/<node>``, so
the file reaches a node in any namespace (a plain ``pgmpc_node:`` key would match the root
namespace only and a namespaced node would keep its defaults).

Security
--------
Every process on a network with the same ``ROS_DOMAIN_ID`` can publish commands to a
plant. Give each site its own domain and restrict discovery
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` keeps traffic on the host, ``OFF`` inside a
process, ``SUBNET`` with ``ROS_STATIC_PEERS`` names the peers). The plant does not trust
the controller and the controller does not trust its inputs: both check what they
receive, which limits a spoofed message to "grid only" but authenticates no one. For a
real deployment authenticate and encrypt DDS with SROS2: a keystore, one enclave per node
(``ros2 security create_enclave <keystore> /pgmpc/pgmpc_node``), permissions that let
``pgmpc_node`` publish only ``/pgmpc/*``, ``/diagnostics`` and ``/policy/query``, and
``ROS_SECURITY_ENABLE=true``, ``ROS_SECURITY_STRATEGY=Enforce``. ``tau`` and ``rho`` can be
set through the parameter services by anyone on the domain; the node validates them and
SROS2 permissions restrict who may call the service.
"""
