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

"""``pgmpc_compare``: the paper's table, the JSON line and one-line errors on bad input."""

import json

import numpy as np
from pgmpc_ros.cli import compare
from pgmpc_ros.cli.compare import main, PAPER_TOTALS
from pgmpc_ros.energy.price_profile import default_prices
from pgmpc_ros.energy.prices import write_prices
import pytest


def run_cli(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_json_last_line_has_one_record_per_controller(capsys):
    rc, out, err = run_cli(capsys, '--steps', '60', '--json')
    assert rc == 0
    record = json.loads(out.strip().splitlines()[-1])
    assert list(record) == ['optimum', 'pgmpc', 'mpc', 'policy']
    for name, rec in record.items():
        assert set(rec) == {'cost', 'max_violation', 'solve_ms_p50', 'wall_s'}
        assert rec['cost'] > 0 and rec['max_violation'] <= 1e-6 and rec['wall_s'] >= 0
    assert record['optimum']['solve_ms_p50'] is None and record['policy']['solve_ms_p50'] is None
    assert record['pgmpc']['solve_ms_p50'] > 0 and record['mpc']['solve_ms_p50'] > 0
    # The optimum is a lower bound on every closed loop of the same length.
    assert all(record['optimum']['cost'] <= r['cost'] + 1e-6 for r in record.values())
    table = out.splitlines()
    assert table[0].split()[:3] == ['controller', 'total', 'cost']
    assert [line.split()[0] for line in table[2:6]] == list(record)


def test_controller_subset_and_rows_beyond_steps_plus_n_are_ignored(capsys, tmp_path):
    prices = default_prices()
    short, long_ = tmp_path / 'short.csv', tmp_path / 'long.csv'
    write_prices(short, prices[:40 + 48])
    write_prices(long_, np.concatenate([prices[:40 + 48], np.full(500, 9.0)]))
    results = []
    for path in (short, long_):
        rc, out, _ = run_cli(capsys, '--prices', str(path), '--steps', '40',
                             '--controllers', 'policy,pgmpc', '--json')
        assert rc == 0
        results.append(json.loads(out.strip().splitlines()[-1]))
    assert list(results[0]) == ['pgmpc', 'policy']
    assert results[0]['pgmpc']['cost'] == results[1]['pgmpc']['cost']
    assert results[0]['policy']['cost'] == results[1]['policy']['cost']


BAD_FILES = {
    'empty.csv': ('', 'empty'),
    'nocol.csv': ('cost\n1.0\n', "no 'price' or 'timestamp' column"),
    'text.csv': ('price\n1.0\nabc\n', 'not a number'),
    'nan.csv': ('price\n1.0\nnan\n', 'not finite'),
    'inf.csv': ('price\ninf\n', 'not finite'),
    'short.csv': ('price\n' + '1.0\n' * 10, 'rows but steps + N'),
}


@pytest.mark.parametrize('name', sorted(BAD_FILES))
def test_bad_price_files_give_one_line_and_status_2(capsys, tmp_path, name):
    content, message = BAD_FILES[name]
    path = tmp_path / name
    path.write_text(content)
    rc, out, err = run_cli(capsys, '--prices', str(path), '--steps', '20')
    assert rc == 2 and out == ''
    assert len(err.strip().splitlines()) == 1 and message in err


@pytest.mark.parametrize('argv, message', [
    (['--prices', '/nonexistent/prices.csv'], 'not found'),
    (['--x0', '3000,100'], 'outside the battery bounds'),
    (['--x0', '100,-1'], 'outside the battery bounds'),
    (['--x0', '100'], 'two finite numbers'),
    (['--x0', 'a,b'], 'two numbers'),
    (['--tau', '-1'], 'tau must be >= 0'),
    (['--rho', '0'], 'rho must be > 0'),
    (['--rho', '-2'], 'rho must be > 0'),
    (['--rho', '1e5'], 'rho must be <= 10000'),
    (['--horizon', '0'], 'horizon N must be an integer >= 1'),
    (['--gamma', '0'], 'gamma must lie in (0, 1]'),
    (['--gamma', '1.5'], 'gamma must lie in (0, 1]'),
    (['--steps', 'many'], 'invalid int value'),
    (['--controllers', 'pgmpc,magic'], '--controllers'),
    (['--steps', '2000'], 'rows but steps + N'),
])
def test_bad_arguments_give_one_line_and_status_2(capsys, argv, message):
    rc, out, err = run_cli(capsys, *argv)
    assert rc == 2 and out == ''
    assert len(err.strip().splitlines()) == 1 and message in err


def test_paper_column_only_on_the_paper_setting():
    """The paper's totals are printed beside ours only when the run is the paper's."""
    from pgmpc_ros.cli.compare import build_parser, format_table, is_paper_setting
    from pgmpc_ros.energy.runs import run
    from pgmpc_ros.energy.scenario import default_scenario
    assert is_paper_setting(build_parser().parse_args([]))
    assert not is_paper_setting(build_parser().parse_args(['--rho', '2.0']))
    results = {'policy': run('policy', default_scenario(steps=48))}
    table = format_table(results, paper=True)
    assert 'paper cost' in table.splitlines()[0]
    assert f'{PAPER_TOTALS["policy"]:.0f}' in table.splitlines()[2]
    assert 'paper cost' not in format_table(results, paper=False)


def test_shared_argument_helpers(capsys):
    """The helpers of pgmpc_ros.cli.args every command uses, and every parser uses them."""
    from pgmpc_ros.cli import args, demo, mismatch, nonlinear, plot, sweep
    from pgmpc_ros.cli.bench import command as bench
    from pgmpc_ros.energy.scenario import ScenarioError
    assert args.parse_names(' policy,optimum ,policy', ('optimum', 'pgmpc', 'policy'),
                            '--x') == ['optimum', 'policy']
    assert args.parse_names('NONE', ('a',), '--x', allow_none=True) == []
    assert args.parse_names('', ('a',), '--x', allow_empty=True) == []
    for text, kwargs in (('', {}), ('a,b', {}), ('none', {'allow_empty': True})):
        with pytest.raises(ScenarioError, match='--x takes a comma list of a, got'):
            args.parse_names(text, ('a',), '--x', **kwargs)
    np.testing.assert_array_equal(args.parse_x0('10, 20.5'), [10.0, 20.5])
    np.testing.assert_array_equal(args.parse_x0(None), args.DEFAULT_X0)
    for bad in ('1', '1,2,3', 'a,b', 'nan,1', '1,inf'):
        with pytest.raises(ScenarioError, match='--x0'):
            args.parse_x0(bad)
    assert args.parse_int_list('24, 48,96,', '--x') == [24, 48, 96]
    for bad, words in (('a,b', 'integers, got'), ('', 'integers >= 1'), ('3,0', 'integers >= 1')):
        with pytest.raises(ScenarioError, match=f'--x must be a comma list of {words}'):
            args.parse_int_list(bad, '--x')
    assert args.check_at_least(1, '--x') == 1
    with pytest.raises(ScenarioError, match='--x must be >= 2, got 1'):
        args.check_at_least(1, '--x', low=2)
    assert args.usage_error('pgmpc_x', ValueError('first\nsecond')) == 2
    assert capsys.readouterr().err == 'pgmpc_x: error: first\n'
    for module in (bench, compare, demo, mismatch, nonlinear, plot, sweep):
        parser = module.build_parser()
        required = ['-o', 'x.png'] if module is plot else []
        assert isinstance(parser, args.OneLineParser)
        assert parser.description == module.__doc__.strip().splitlines()[0]
        with pytest.raises(parser.error_type, match='unrecognized arguments: --bogus'):
            parser.parse_args(required + ['--bogus'])
        assert parser.parse_args(required + ['--quiet']).quiet
    assert demo.build_parser().error_type is demo.DemoError


def test_a_price_file_with_a_byte_order_mark_reads_as_without(capsys, tmp_path):
    plain, bom = tmp_path / 'plain.csv', tmp_path / 'bom.csv'
    write_prices(plain, default_prices()[:60])
    bom.write_bytes(b'\xef\xbb\xbf' + plain.read_bytes().replace(b'\n', b'\r\n'))
    costs = []
    for path in (plain, bom):
        rc, out, err = run_cli(capsys, '--prices', str(path), '--steps', '12',
                               '--controllers', 'policy', '--json')
        assert rc == 0, err
        costs.append(json.loads(out.strip().splitlines()[-1])['policy']['cost'])
    assert costs[0] == costs[1]


def test_load_prices_names_the_real_line_past_blank_lines(tmp_path):
    from pgmpc_ros.energy.prices import load_prices
    from pgmpc_ros.energy.scenario import ScenarioError
    path = tmp_path / 'gaps.csv'
    path.write_text('price\n1.0\n\n\n2.0\nabc\n')
    with pytest.raises(ScenarioError, match=r'gaps.csv:6: price .abc. is not a number'):
        load_prices(path)
    path.write_text('\n\nprice,other\n1.5,9\n\n2.5,9\n')
    np.testing.assert_array_equal(load_prices(path), [1.5, 2.5])


def test_with_gamma_below_one_the_optimum_is_still_the_least_total(capsys):
    rc, out, _ = run_cli(capsys, '--steps', '96', '--gamma', '0.97', '--json')
    assert rc == 0
    costs = {name: r['cost'] for name, r in json.loads(out.strip().splitlines()[-1]).items()}
    assert all(costs['optimum'] <= cost + 1e-6 for cost in costs.values()), costs


def test_a_full_horizon_program_that_cannot_be_solved_is_one_line(capsys, tmp_path):
    path = tmp_path / 'huge.csv'
    write_prices(path, np.full(200, 1e300))
    rc, out, err = run_cli(capsys, '--prices', str(path), '--steps', '24',
                           '--controllers', 'optimum')
    assert rc == 1 and out == ''
    assert err.strip().splitlines() == [err.strip()] and 'optimum not solved' in err


def test_json_line_is_strict_json():
    from pgmpc_ros.cli.args import json_line
    text = json_line({'a': float('nan'), 'b': [np.float64(1.5), np.inf], 'c': np.arange(2)})
    assert json.loads(text, parse_constant=lambda name: pytest.fail(name)) == {
        'a': None, 'b': [1.5, None], 'c': [0, 1]}
