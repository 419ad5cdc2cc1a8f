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
Progress bars of the long commands: on stderr when it is a terminal, never on stdout.

Each command runs on a stderr that says it is a terminal (the bar is drawn there), with
``--quiet`` (nothing) and with pytest's captured stderr (not a terminal: nothing); with
``--json`` its last stdout line is still the one JSON object.
"""

import io
import json
import sys

from pgmpc_ros.cli import compare, demo, mismatch
import pytest

#: Command, its arguments (with --json), the bar's label, the steps it counts, needs ROS.
COMMANDS = {
    'compare': (compare.main, ['--steps', '24', '--controllers', 'optimum,pgmpc,policy'],
                'compare', '48/48', False),
    'mismatch': (mismatch.main, ['--steps', '12', '--controllers', 'pgmpc,policy'],
                 'mismatch', '48/48', False),
    'demo': (demo.main, ['--steps', '12', '--baselines', 'policy'], 'ROS', '12/12', True),
}


class FakeTerminal(io.StringIO):
    """A text stream that says it is a terminal."""

    def isatty(self):
        return True


def run_command(name, request, capsys, monkeypatch, *extra, tty=True):
    """Run a command with ``--json``; return ``(stdout, what the terminal got)``."""
    main, argv, _, _, ros = COMMANDS[name]
    if ros:
        request.getfixturevalue('ros_isolated')
    terminal = FakeTerminal()
    if tty:
        monkeypatch.setattr(sys, 'stderr', terminal)
    assert main(argv + ['--json', *extra]) == 0
    captured = capsys.readouterr()
    return captured.out, terminal.getvalue() if tty else captured.err


def assert_ends_with_json(out):
    lines = out.strip().splitlines()
    assert isinstance(json.loads(lines[-1]), dict)
    assert all('\r' not in line and '%|' not in line for line in lines)


@pytest.mark.parametrize('name', sorted(COMMANDS))
def test_bar_goes_to_a_terminal_stderr_and_stdout_ends_with_json(request, capsys,
                                                                 monkeypatch, name):
    out, terminal = run_command(name, request, capsys, monkeypatch)
    assert_ends_with_json(out)
    _, _, label, done, _ = COMMANDS[name]
    assert label in terminal and done in terminal


@pytest.mark.parametrize('name', sorted(COMMANDS))
def test_quiet_and_a_captured_stderr_draw_no_bar(request, capsys, monkeypatch, name):
    out, terminal = run_command(name, request, capsys, monkeypatch, '--quiet')
    assert_ends_with_json(out)
    assert terminal == ''
    out, err = run_command(name, request, capsys, monkeypatch, tty=False)
    assert_ends_with_json(out)
    assert err == ''


def test_demo_bar_counts_every_ros_run_then_the_baselines(request, capsys, monkeypatch,
                                                          tmp_path):
    out, terminal = run_command('demo', request, capsys, monkeypatch, '--bag',
                                str(tmp_path / 'bags'))
    assert_ends_with_json(out)
    # pgmpc, mpc and policy through ROS for Figure 1, then the core policy baseline.
    assert 'ROS' in terminal and '36/36' in terminal
    assert 'baselines' in terminal and '12/12' in terminal
    assert (tmp_path / 'bags' / demo.FIGURE_NAME).is_file()
