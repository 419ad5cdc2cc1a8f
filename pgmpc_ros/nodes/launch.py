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
The console scripts of the nodes: a Ctrl-C while a node's modules still load ends quietly.

Importing a node module loads rclpy, numpy, scipy and the solvers, which takes a second or
more. A ``KeyboardInterrupt`` raised in that time can land anywhere: in the interrupted
import (a traceback), or in a callback of the import machinery, where Python prints
"Exception ignored" and drops it, so the node then runs as if nobody had pressed Ctrl-C.
The entry points therefore name these small functions, which import the node's module
while SIGINT only takes note, and then exit 130 (as
:func:`pgmpc_ros.nodes.main.run_node` gives for a Ctrl-C later on) or call its ``main``.
``python -m pgmpc_ros.nodes.<node>`` runs the same ``main`` without the guard.
"""

import importlib
import signal
import sys


def _run(module: str) -> int:
    """Import ``pgmpc_ros.nodes.<module>`` and return its ``main()``; 130 on a Ctrl-C."""
    stops = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: stops.append(signum))
    try:
        main = importlib.import_module(f'pgmpc_ros.nodes.{module}').main
    finally:
        signal.signal(signal.SIGINT, previous)
    if stops:
        print(f'{module}: interrupted while starting', file=sys.stderr)
        return 130
    return main()


def pgmpc_node() -> int:
    """Run ``pgmpc_node``."""
    return _run('pgmpc_node')


def plant_sim_node() -> int:
    """Run ``plant_sim_node``."""
    return _run('plant_sim_node')


def policy_node() -> int:
    """Run ``policy_node``."""
    return _run('policy_node')


def bag_recorder_node() -> int:
    """Run ``bag_recorder_node``."""
    return _run('bag_recorder_node')


def bag_player_node() -> int:
    """Run ``bag_player_node``."""
    return _run('bag_player_node')
