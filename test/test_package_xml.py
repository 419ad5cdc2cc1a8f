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
package.xml as rosdep, colcon and bloom read it: format 3, keys that resolve, the licence.

The keys are held against ``test/rosdep_keys.yaml``, the list checked in ros/rosdistro
(it names the file and version each key was found in): a key added to package.xml without
being looked up there fails here, and so does a key dropped from one of the two.
"""

from pathlib import Path
import re
import xml.etree.ElementTree as ET

from catkin_pkg.package import parse_package
import yaml

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_XML = ROOT / 'package.xml'
KEYS = yaml.safe_load((ROOT / 'test' / 'rosdep_keys.yaml').read_text(encoding='utf-8'))
FORMAT3_SCHEMA = 'http://download.ros.org/schema/package_format3.xsd'
DEPEND_TAGS = ('depend', 'build_depend', 'build_export_depend', 'buildtool_depend',
               'exec_depend', 'test_depend', 'doc_depend')


def _declared_keys() -> set:
    root = ET.parse(PACKAGE_XML).getroot()
    return {el.text.strip() for tag in DEPEND_TAGS for el in root.iter(tag)}


def _requirement_names(text: str) -> set:
    """Return the distribution names of setup.py's requirement strings (lower case)."""
    names = re.findall(r"'([A-Za-z0-9_.\-]+)(?:\[[^\]]*\])?\s*(?:[<>=!~][^']*)?'", text)
    return {name.lower() for name in names}


def test_declared_keys_are_the_checked_list():
    declared, checked = _declared_keys(), set(KEYS['keys'])
    assert declared - checked == set(), (
        f'keys not looked up in ros/rosdistro (add them to test/rosdep_keys.yaml with the '
        f'file they are in): {sorted(declared - checked)}')
    assert checked - declared == set(), (
        f'test/rosdep_keys.yaml lists keys package.xml does not declare: '
        f'{sorted(checked - declared)}')


def test_every_key_names_its_rosdistro_file():
    files = {'jazzy/distribution.yaml', 'rosdep/python.yaml', 'rosdep/base.yaml'}
    for key, where in KEYS['keys'].items():
        assert where['file'] in files, key
        if where['file'] == 'jazzy/distribution.yaml':
            assert where.get('repository'), f'{key}: the releasing repository is missing'
        else:
            assert where.get('pypi') or where['file'] == 'rosdep/base.yaml', key
    assert KEYS['distro'] == 'jazzy'


def test_no_known_wrong_keys():
    """Names that look like keys but are none (rosdep install fails on them)."""
    declared = _declared_keys()
    for wrong in ('python3-casadi-pip', 'python3-clarabel-pip', 'python3-rosbags-pip'):
        assert wrong not in declared


def test_python_keys_match_setup_requirements():
    """Each pip distribution behind a key, and each one without a key, is in setup.py."""
    setup_names = _requirement_names((ROOT / 'setup.py').read_text(encoding='utf-8'))
    keyed = {w['pypi'].lower() for w in KEYS['keys'].values() if w.get('pypi')}
    missing = sorted(n for n in keyed | {n.lower() for n in KEYS['pip_only']}
                     if n not in setup_names)
    assert not missing, f'not in setup.py install_requires or extras: {missing}'


def test_every_run_requirement_has_a_key_or_a_pip_step():
    """setup.py's install_requires, each resolved by a checked key or a documented pip step."""
    setup = (ROOT / 'setup.py').read_text(encoding='utf-8')
    block = setup[setup.index('install_requires=['):setup.index('extras_require=')]
    keyed = {w['pypi'].lower() for w in KEYS['keys'].values() if w.get('pypi')}
    uncovered = sorted(_requirement_names(block) - keyed - {n.lower() for n in KEYS['pip_only']}
                       - {'setuptools'})
    assert not uncovered, f'no rosdep key and no pip step for: {uncovered}'


def test_pip_only_dependencies_are_documented_in_package_xml():
    """A dependency without a key is a pip step, written where rosdep users read."""
    text = PACKAGE_XML.read_text(encoding='utf-8')
    comment = ' '.join(re.findall(r'<!--(.*?)-->', text, flags=re.S))
    for name in KEYS['pip_only']:
        assert re.search(rf"pip install[^\n]*'{re.escape(name)}[<>=]", comment), name


def test_imported_ros_packages_are_declared():
    """The ROS message packages the code imports are exec dependencies."""
    imported = set()
    for path in (ROOT / 'pgmpc_ros').rglob('*.py'):
        for mod in re.findall(r'^\s*(?:from|import)\s+([a-z_]+_(?:msgs|interfaces))\b',
                              path.read_text(encoding='utf-8'), flags=re.M):
            imported.add(mod)
    assert imported, 'the scan found no message package (the pattern is wrong)'
    assert imported <= _declared_keys(), sorted(imported - _declared_keys())


def test_format3_with_schema_and_valid_for_catkin_pkg():
    text = PACKAGE_XML.read_text(encoding='utf-8')
    assert re.search(r'<\?xml-model href="' + re.escape(FORMAT3_SCHEMA)
                     + r'" schematypens="http://www.w3.org/2001/XMLSchema"\?>', text)
    package = parse_package(str(PACKAGE_XML))
    package.validate()     # the format-3 rules rosdep and bloom apply; raises if broken
    assert package.package_format == 3
    assert package.licenses == ['Apache-2.0']


def test_license_file_is_the_apache_text():
    text = (ROOT / 'LICENSE').read_text(encoding='utf-8')
    assert 'Apache License' in text and 'Version 2.0, January 2004' in text
    assert 'TERMS AND CONDITIONS FOR USE, REPRODUCTION, AND DISTRIBUTION' in text
    assert 'END OF TERMS AND CONDITIONS' in text
    assert len(text.split()) > 1500, 'not the full licence text'
    assert "license='Apache-2.0'" in (ROOT / 'setup.py').read_text(encoding='utf-8')
