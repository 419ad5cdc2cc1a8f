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
The README's topic and parameter tables, rendered from the code that defines them.

``test/test_readme.py`` checks that README.md holds exactly these tables, so the
documentation cannot drift from the topics, QoS profiles and parameter declarations.
Regenerate them with ``python -m pgmpc_ros.nodes.reference``.
"""

import importlib
from typing import Dict, List, Sequence, Tuple

from pgmpc_ros import interface
from pgmpc_ros.nodes import qos
from pgmpc_ros.nodes.parameters import ParamSpec
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

#: Topic -> (publishers, subscribers), as the nodes create them.
TOPIC_ENDS: Dict[str, Tuple[str, str]] = {
    interface.CLOCK: ('plant_sim_node, bag_player_node', 'all nodes (use_sim_time)'),
    interface.STATE: ('plant_sim_node, bag_player_node', 'pgmpc_node, policy_node (control)'),
    interface.PRICE_FORECAST: ('plant_sim_node, bag_player_node',
                               'pgmpc_node, policy_node (control; guide: trailing_quantile)'),
    interface.COMMAND: ('pgmpc_node, policy_node (control)',
                        'plant_sim_node, bag_player_node (lockstep)'),
    interface.PLAN: ('pgmpc_node', '-'),
    interface.X_F: ('pgmpc_node', '-'),
    interface.DIAGNOSTICS: ('pgmpc_node, plant_sim_node, policy_node', '-'),
    interface.POLICY_QUERY: ('pgmpc_node (policy_source: topic)', 'policy_node (guide)'),
    interface.POLICY_ANSWER: ('policy_node (guide)', 'pgmpc_node (policy_source: topic)'),
    interface.PLANT_COST: ('plant_sim_node', '-'),
}

#: The node modules whose ``SPECS`` are documented, in the README's order.
NODE_MODULES = ('pgmpc_node', 'plant_sim_node', 'policy_node', 'bag_player_node')


def qos_text(profile) -> str:
    """Return a QoS profile in a few words, e.g. ``reliable, transient local, depth 1``."""
    reliability = ('reliable' if profile.reliability == ReliabilityPolicy.RELIABLE
                   else 'best effort')
    durability = ('transient local' if profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                  else 'volatile')
    return f'{reliability}, {durability}, depth {profile.depth}'


def topic_table() -> str:
    """Return the markdown table of every topic: name, type, QoS, publishers, subscribers."""
    rows = ['| topic | type | QoS | published by | subscribed by |',
            '|---|---|---|---|---|']
    for topic, msgtype in interface.TOPIC_TYPES.items():
        pub, sub = TOPIC_ENDS[topic]
        rows.append(f'| `{topic}` | `{msgtype}` | {qos_text(qos.TOPIC_QOS[topic])} '
                    f'| {pub} | {sub} |')
    return '\n'.join(rows)


def _value(value) -> str:
    if isinstance(value, str):
        return f"`'{value}'`"
    if isinstance(value, bool):
        return f'`{str(value).lower()}`'
    return f'`{value}`'


def _range(spec: ParamSpec) -> str:
    if spec.low is None and spec.high is None:
        return '-'
    return f'[{spec.low:g}, {spec.high:g}]'


def parameter_table(specs: Sequence[ParamSpec]) -> str:
    """Return the markdown table of ``specs``: name, type, range, default, runtime, meaning."""
    rows = ['| parameter | type | range | default | runtime | meaning |',
            '|---|---|---|---|---|---|']
    for spec in specs:
        kind = type(spec.default).__name__
        if isinstance(spec.default, list):
            kind = f'{type(spec.default[0]).__name__}[]'
        rows.append(f'| `{spec.name}` | {kind} | {_range(spec)} | {_value(spec.default)} '
                    f'| {"no" if spec.read_only else "yes"} '
                    f'| {spec.description.replace("|", "/")} |')
    return '\n'.join(rows)


def node_specs() -> List[Tuple[str, Sequence[ParamSpec]]]:
    """Return ``[(node, SPECS)]`` of the documented nodes."""
    return [(name, importlib.import_module(f'pgmpc_ros.nodes.{name}').SPECS)
            for name in NODE_MODULES]


def shared_specs(nodes: Sequence[Tuple[str, Sequence[ParamSpec]]]) -> Dict[str, list]:
    """Return ``{name: [node, ...]}`` of the parameters several nodes declare alike."""
    seen: Dict[str, Tuple[str, List[str]]] = {}
    for node, specs in nodes:
        for spec in specs:
            seen.setdefault(repr(spec), (spec.name, []))[1].append(node)
    return {name: nodes for name, nodes in seen.values() if len(nodes) > 1}


def tables() -> str:
    """
    Return the README's interface block: the topic table, then the parameter tables.

    A parameter several nodes declare alike (the model numbers, ``site_id``, the guide
    policy's) is in one table, with the nodes that take it; each node's own table follows.
    """
    nodes = node_specs()
    shared = shared_specs(nodes)
    parts = ['### Topics', '', topic_table(), '', '### Parameters of several nodes', '']
    common = {spec.name: spec for _, specs in nodes for spec in specs if spec.name in shared}
    rows = parameter_table(list(common.values())).splitlines()
    parts += [rows[0] + ' nodes |', rows[1] + '---|']
    parts += [f'{row} {", ".join(shared[name])} |' for name, row in zip(common, rows[2:])]
    for name, specs in nodes:
        own = [spec for spec in specs if spec.name not in shared]
        parts += ['', f'### `{name}` parameters', '', parameter_table(own)]
    return '\n'.join(parts)


def main() -> int:
    """Print :func:`tables` (paste between the README's ``interface`` markers)."""
    print(tables())
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
