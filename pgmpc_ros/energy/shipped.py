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
The files the package ships under ``config/``, found wherever the package runs from.

``setup.py`` installs ``config/*`` to ``share/pgmpc_ros/config`` (colcon, pip); an
editable install (``pip install -e``) installs no data files, and the files are then those
of the source tree beside the package.
"""

from pathlib import Path
import sys

PACKAGE = 'pgmpc_ros'
#: The excerpt of real Belgian day-ahead prices the tests and the README example use.
MARKET_EXCERPT = 'be_day_ahead_excerpt.csv'


def config_file(name: str) -> Path:
    """
    Return the path of the shipped file ``config/<name>``.

    Raises
    ------
    FileNotFoundError
        Neither the source tree nor an install prefix has it.

    """
    candidates = [Path(__file__).resolve().parents[2] / 'config' / name,
                  Path(sys.prefix) / 'share' / PACKAGE / 'config' / name]
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory(PACKAGE)) / 'config' / name)
    except Exception:  # no ament index (a plain pip install): the other places only
        pass
    for path in candidates:
        if path.is_file():
            return path
    raise FileNotFoundError(f'shipped file config/{name} not found (looked in '
                            f'{", ".join(str(p.parent) for p in candidates)})')
