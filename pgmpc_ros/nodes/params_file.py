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
ROS params files (``--ros-args --params-file FILE``) read as rcl reads them.

rcl applies a file's sections whose key names the node (``/**``, ``/**/pgmpc_node``,
``/site_001/pgmpc_node``, ``pgmpc_node`` for the root namespace; ``*`` stands for one
name, ``**`` for any number). It accepts silently what is no use: an empty file, a bare
scalar, keys the node does not declare. Here such a file is an error
(:class:`ParamsFileError`) and the unknown keys are named (:func:`unknown_keys`), so a
typo does not leave a node on its defaults unnoticed. Nothing here imports rclpy.
"""

from pathlib import Path
import re
from typing import Dict, Iterable, List, Sequence

import yaml

#: Parameters every ROS node has: never unknown.
STANDARD_PARAMETERS = frozenset({'use_sim_time', 'start_type_description_service'})


class ParamsFileError(ValueError):
    """A params file a node cannot use (one-line message)."""


def key_pattern(key: str):
    """Return the regex a params-file section key matches node names with."""
    pattern = ''
    for part in str(key).strip('/').split('/'):
        if part == '**':
            pattern += '(?:/[^/]+)*'
        else:
            pattern += '/' + ('[^/]+' if part == '*' else re.escape(part))
    return re.compile(pattern + '$')


def load(path) -> dict:
    """
    Return a params file's sections (node key -> section).

    Raises
    ------
    ParamsFileError
        The file cannot be read, is not YAML, is empty, or is not a mapping of node
        sections each with a ``ros__parameters`` mapping.

    """
    try:
        data = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
    except OSError as exc:
        raise ParamsFileError(f'cannot read params file {path}: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise ParamsFileError(f'params file {path} is not YAML: '
                              f'{str(exc).splitlines()[0]}') from None
    if data is None or data == {}:
        raise ParamsFileError(f'params file {path} is empty')
    if not isinstance(data, dict):
        raise ParamsFileError(f'params file {path} must be a mapping of node names to '
                              f'{{ros__parameters: {{...}}}}, not a {type(data).__name__}')
    for key, section in data.items():
        if not (isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict)):
            raise ParamsFileError(f'section {key!r} of params file {path} has no '
                                  'ros__parameters mapping')
    return data


def node_parameters(data: dict, node_fqn: str) -> Dict[str, object]:
    """Return the parameters the sections naming ``node_fqn`` set (later ones override)."""
    values: Dict[str, object] = {}
    for key, section in data.items():
        if key_pattern(key).match(node_fqn):
            values.update(section['ros__parameters'])
    return values


def names_node(data: dict, node_fqn: str) -> bool:
    """Return whether any section of the file names ``node_fqn``."""
    return any(key_pattern(key).match(node_fqn) for key in data)


def unknown_keys(values: Dict[str, object], declared: Iterable[str]) -> List[str]:
    """Return the keys of ``values`` no declared parameter has (sorted)."""
    known = set(declared) | STANDARD_PARAMETERS
    return sorted(k for k in values if k not in known)


def params_files(args: Sequence[str]) -> List[str]:
    """Return the ``--params-file`` arguments of a command line's ``--ros-args`` sections."""
    files, in_ros_args = [], False
    items = list(args)
    for i, arg in enumerate(items):
        if arg == '--ros-args':
            in_ros_args = True
        elif arg == '--':
            in_ros_args = False
        elif in_ros_args and arg == '--params-file' and i + 1 < len(items):
            files.append(items[i + 1])
    return files
