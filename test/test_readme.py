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

"""The README against the code: interface tables, console scripts, the test command."""

from pathlib import Path
import re

from pgmpc_ros.nodes.reference import tables

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / 'README.md').read_text()
BEGIN, END = '<!-- interface:begin -->', '<!-- interface:end -->'


def test_interface_tables_are_the_code_s():
    block = README.split(BEGIN, 1)[1].split(END, 1)[0].strip()
    assert block == tables(), \
        'README tables are stale: python -m pgmpc_ros.nodes.reference, paste between markers'


def test_every_console_script_is_documented():
    setup = (ROOT / 'setup.py').read_text()
    scripts = re.findall(r"'(\w+) = pgmpc_ros\.", setup)
    assert len(scripts) >= 10
    missing = [s for s in scripts if f'`{s}`' not in README and f'{s} ' not in README]
    assert not missing, missing


def test_ci_runs_the_readme_test_command():
    command = 'python -m pytest test'
    assert f'```bash\n{command}\n```' in README
    assert re.search(rf'^{re.escape(command)}$', (ROOT / '.ci' / 'run').read_text(), re.M)
