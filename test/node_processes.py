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

"""Start the package's nodes as OS processes and stop them (for the multi-process tests)."""

from pathlib import Path
import signal
import subprocess
import sys
import threading

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config' / 'pgmpc.yaml'


def node_process(module, env, *params, namespace=None):
    """Start ``pgmpc_ros.nodes.<module>`` with the YAML and ``-p name:=value`` overrides."""
    args = [sys.executable, '-m', f'pgmpc_ros.nodes.{module}', '--ros-args',
            '--params-file', str(CONFIG)]
    if namespace is not None:
        args += ['-r', f'__ns:={namespace}']
    for name, value in params:
        args += ['-p', f'{name}:={value}']
    return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)


def finish(proc, sig=signal.SIGINT, timeout=20.0):
    """Stop a process with ``sig`` if it still runs, wait for it; return (status, output)."""
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate(timeout=10)
    return proc.returncode, out


def wait_for_log(proc, name, timeout=60.0):
    """
    Read ``proc``'s output until a log line of node ``name``; return the lines read.

    A node logs its first line once it is built, so a signal sent after it finds the node
    spinning (or about to), however loaded the machine is. The process is killed if no
    such line comes within ``timeout`` seconds (its output then ends).
    """
    killer = threading.Timer(timeout, proc.kill)
    killer.start()
    lines = []
    try:
        for line in proc.stdout:
            lines.append(line)
            if f'[{name}' in line:
                break
    finally:
        killer.cancel()
    return lines
