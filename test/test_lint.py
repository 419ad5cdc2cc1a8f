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

"""The ament linters as tests: flake8, pep257, xmllint, and the copyright header."""

import ast
from pathlib import Path
import re
import shutil
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
PY_PATHS = [str(ROOT / 'pgmpc_ros'), str(ROOT / 'test'), str(ROOT / 'setup.py')]


@pytest.mark.linter
def test_flake8():
    # In a fresh process: flake8 forks worker processes, and a fork of this process, whose
    # earlier tests left DDS and executor threads behind, can deadlock.
    code = 'import sys; from ament_flake8.main import main; sys.exit(main(argv=sys.argv[1:]))'
    done = subprocess.run([sys.executable, '-c', code, *PY_PATHS], capture_output=True,
                          text=True, timeout=600)
    errors = [line for line in done.stdout.splitlines() if re.match(r'^/.*:\d+:\d+: ', line)]
    assert done.returncode == 0, f'flake8 found {len(errors)} errors:\n' + '\n'.join(errors)


@pytest.mark.linter
def test_pep257():
    from ament_pep257.main import main
    assert main(argv=PY_PATHS) == 0, 'pep257 found errors (see the output above)'


@pytest.mark.linter
@pytest.mark.skipif(shutil.which('xmllint') is None, reason='xmllint (libxml2-utils) missing')
def test_xmllint(capsys):
    """
    package.xml against the format-3 schema its ``xml-model`` line names.

    xmllint fetches the schema over HTTP. Where that host cannot be reached (CI and the
    developers' machines reach package registries only) it cannot validate: the file must
    then be well formed and the schema download the only complaint; the format-3 rules are
    checked offline by test/test_package_xml.py (catkin_pkg, as rosdep and bloom read it).
    """
    from ament_xmllint.main import main
    if main(argv=[str(ROOT / 'package.xml')]) == 0:
        return
    errors = capsys.readouterr().err
    unreachable = 'failed to load external entity "http://download.ros.org/schema/'
    assert unreachable in errors and 'failed to compile' in errors, errors
    well_formed = subprocess.run(['xmllint', '--noout', str(ROOT / 'package.xml')],
                                 capture_output=True, text=True, timeout=60)
    assert well_formed.returncode == 0, well_formed.stderr


@pytest.mark.linter
def test_copyright():
    """Every Python file starts with the Apache-2.0 header (ament_copyright is not on PyPI)."""
    missing = []
    for path in sorted(ROOT.glob('pgmpc_ros/**/*.py')) + sorted(ROOT.glob('test/**/*.py')):
        head = path.read_text(encoding='utf-8')[:600]
        if path.stat().st_size and not (
                'Copyright 20' in head and 'Licensed under the Apache License' in head):
            missing.append(str(path.relative_to(ROOT)))
    assert not missing, 'files without the copyright header: ' + ', '.join(missing)


#: The longest function the package's style allows, in lines with its docstring.
MAX_FUNCTION_LINES = 80


@pytest.mark.linter
def test_no_function_longer_than_80_lines():
    """Every function of the package, docstring included, fits in 80 lines."""
    long = []
    for path in sorted(ROOT.glob('pgmpc_ros/**/*.py')):
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    long.append(f'{path.relative_to(ROOT)}:{node.lineno} {node.name} {lines}')
    assert not long, 'functions over 80 lines: ' + ', '.join(long)
