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

"""``pgmpc_nonlinear``: the nonlinear example's table, its JSON line and its errors."""

import json

from pgmpc_ros.cli.nonlinear import main
import pytest


def test_short_run_prints_three_rows_and_pgmpc_beats_the_policy(capsys):
    assert main(['--steps', '24', '--horizon', '12', '--json']) == 0
    out = capsys.readouterr().out.strip().splitlines()
    record = json.loads(out[-1])
    assert set(record) == {'pgmpc', 'mpc', 'policy'}
    for row in record.values():
        assert row['max_violation'] <= 1e-6 and row['cost'] > 0.0
    assert record['pgmpc']['cost'] <= record['policy']['cost'] + 1e-6
    assert record['policy']['solve_ms_p50'] is None
    assert record['pgmpc']['solve_ms_p50'] > 0.0
    assert any(line.startswith('pgmpc ') for line in out)


@pytest.mark.parametrize('argv, words', [
    (['--x0', '1,2,3'], 'two'),
    (['--x0', '5000,10'], 'outside the battery bounds'),
    (['--rho', '0'], 'rho must be > 0'),
    (['--steps', '0'], '>= 1'),
    (['--steps', '5000'], 'rows'),
    (['--prices', '/nonexistent.csv'], 'not found'),
    (['--bogus'], 'unrecognized'),
])
def test_bad_input_is_one_line_and_status_2(argv, words, capsys):
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ''
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('pgmpc_nonlinear: error:') and words in err[0]


def test_a_policy_cost_of_zero_prints_no_percentage(capsys, tmp_path):
    """Full batteries at a price above the threshold: the batteries cover the demand."""
    from pgmpc_ros.energy.prices import write_prices
    path = tmp_path / 'high.csv'
    write_prices(path, [3.0] * 40)
    assert main(['--prices', str(path), '--x0', '2400,33600', '--steps', '10', '--horizon',
                 '6', '--json']) == 0
    out = capsys.readouterr().out.strip().splitlines()
    record = json.loads(out[-1])
    assert record['policy']['cost'] == 0.0
    policy_row = next(line for line in out if line.startswith('policy '))
    assert '%' not in policy_row and ' - ' in policy_row
