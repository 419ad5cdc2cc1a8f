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

"""Market price files on the command line: bad input is one line and exit 2, no traceback."""

import json
import subprocess
import sys

from pgmpc_ros.cli.compare import main
import pytest

HOURS = ''.join(f'2024-01-0{1 + h // 24}T{h % 24:02d}:00:00+01:00,{(h % 24) * 10.0 - 40.0}\n'
                for h in range(72))

BAD = {
    'stamp.csv': ('timestamp,price\n2024-01-01T00:00:00Z,1.0\nnoon,2.0\n', ':3: timestamp'),
    'repeat.csv': ('timestamp,price\n2024-01-01T00:00:00Z,1.0\n2024-01-01T00:00:00Z,2.0\n',
                   ':3: timestamp'),
    'back.csv': ('timestamp,price\n2024-01-01T01:00:00Z,1.0\n2024-01-01T00:00:00Z,2.0\n',
                 'goes back'),
    'gap.csv': ('timestamp,price\n2024-01-01T00:00:00Z,1\n2024-01-01T01:00:00Z,1\n'
                '2024-01-01T05:00:00Z,1\n', ':4: gap: 3 missing'),
    'text.csv': ('timestamp,price\n2024-01-01T00:00:00Z,1.0\n2024-01-01T01:00:00Z,high\n',
                 ':3: price'),
    'nan.csv': ('timestamp,price\n2024-01-01T00:00:00Z,nan\n2024-01-01T01:00:00Z,1.0\n',
                'not finite'),
}


def run_cli(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize('name', sorted(BAD))
def test_bad_price_file_is_one_line_naming_the_line_and_exit_2(capsys, tmp_path, name):
    content, message = BAD[name]
    path = tmp_path / name
    path.write_text(content)
    rc, out, err = run_cli(capsys, '--prices', str(path), '--steps', '4', '--horizon', '2')
    assert rc == 2 and out == ''
    lines = err.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and message in lines[0], err


def test_bad_price_file_from_the_console_has_no_traceback(tmp_path):
    path = tmp_path / 'gap.csv'
    path.write_text(BAD['gap.csv'][0])
    done = subprocess.run([sys.executable, '-m', 'pgmpc_ros.cli.compare', '--prices',
                           str(path)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stdout == ''
    assert done.stderr.strip().splitlines() == [
        f'pgmpc_compare: error: {path}:4: gap: 3 missing interval(s) of 3600 s after '
        '2024-01-01T01:00:00Z (--fill hold holds the last price over gaps)']


def test_hourly_file_with_negative_prices_runs(capsys, tmp_path):
    path = tmp_path / 'hours.csv'
    path.write_text('timestamp,price_eur_per_mwh\n' + HOURS)
    rc, out, err = run_cli(capsys, '--prices', str(path), '--steps', '48', '--horizon', '24',
                           '--controllers', 'optimum,pgmpc,mpc,policy', '--json')
    assert rc == 0, err
    record = json.loads(out.strip().splitlines()[-1])
    for name, rec in record.items():
        assert rec['max_violation'] <= 1e-6, name
    assert record['optimum']['cost'] <= record['pgmpc']['cost'] + 1e-6
