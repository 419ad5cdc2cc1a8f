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

"""Grid cells on every engine (this process, a process pool, Dask): the same results."""

import csv
from dataclasses import replace
from functools import partial
import sys

import numpy as np
from pgmpc_ros.cli import sweep, tune as tune_cli
from pgmpc_ros.cli.cells import CellEngine, run_cells
from pgmpc_ros.energy.backtest import Period
from pgmpc_ros.energy.policies import GuideSettings
from pgmpc_ros.energy.scenario import default_scenario
from pgmpc_ros.energy.tuning import tune
import pytest

STEPS = 48
PAIRS = [(0.0, 0.5), (840.0, 0.5), (840.0, 2.0), (1680.0, 1.0)]


@pytest.fixture(scope='module')
def scenario():
    return default_scenario(steps=STEPS).replace(x0=np.array([0.0, 0.0]))


@pytest.fixture(scope='module')
def cluster():
    """Start a Dask cluster of threads in this process, for the whole module."""
    distributed = pytest.importorskip('distributed')
    with distributed.LocalCluster(processes=False, n_workers=1, threads_per_worker=2,
                                  dashboard_address=None) as local:
        yield local


def without_wall_time(cells):
    """Return the cells with their wall time (the one figure that varies) set to 0."""
    return [replace(c, wall_s=0.0) for c in cells]


def test_every_engine_gives_the_cells_of_this_process_in_order(scenario, cluster):
    fn = partial(sweep.evaluate_pair, scenario, 'grid', 'production')
    here = run_cells(fn, PAIRS)
    assert [(c.tau, c.rho) for c in here] == PAIRS
    assert len({c.cost for c in here}) > 1       # different cells, different loops
    finished = []
    pooled = run_cells(fn, PAIRS, workers=2, done=finished.append)
    dask = run_cells(fn, PAIRS, scheduler=cluster.scheduler_address)
    assert without_wall_time(pooled) == without_wall_time(here)
    assert without_wall_time(dask) == without_wall_time(here)
    # done saw every result once, in the order they finished
    assert sorted((c.tau, c.rho) for c in finished) == sorted(PAIRS)
    # a submitted task gives the value of the call in this process
    with CellEngine(scheduler=cluster.scheduler_address) as engine:
        assert engine.submit(sweep.optimum_cost, scenario).result() == \
            sweep.optimum_cost(scenario)


def read_rows(path):
    with path.open(newline='') as handle:
        rows = list(csv.DictReader(handle))
    for row in rows:
        del row['wall_s']
    return rows


def test_sweep_on_a_dask_scheduler_writes_the_local_csv(tmp_path, capsys, cluster):
    common = ['--taus', '0,840', '--rhos', '0.5,2', '--steps', str(STEPS), '--x0', '0,0',
              '--lipschitz', '1.0', '--quiet']
    assert sweep.main(common + ['--workers', '1', '--out-dir', str(tmp_path / 'local')]) == 0
    local_out = capsys.readouterr().out
    assert sweep.main(common + ['--scheduler', cluster.scheduler_address,
                                '--out-dir', str(tmp_path / 'dask')]) == 0
    dask_out = capsys.readouterr().out
    local = read_rows(tmp_path / 'local' / 'sweep.csv')
    assert len(local) == 4
    assert read_rows(tmp_path / 'dask' / 'sweep.csv') == local
    assert dask_out.splitlines()[:4] == local_out.splitlines()[:4]


def test_tune_on_a_dask_cluster_equals_the_run_in_this_process(scenario, cluster):
    history = default_scenario().prices[:200]
    period = Period(scenario.replace(history=history,
                                     guide=GuideSettings('trailing_quantile', 96, 0.5)))
    grids = {'windows': (48, 96), 'quantiles': (0.4, 0.6), 'taus': (840.0, 1680.0),
             'rhos': (0.5, 2.0)}
    here = tune(period, **grids)
    finished = []
    with CellEngine(scheduler=cluster.scheduler_address) as engine:
        dask = tune(period, engine.run, done=finished.append, **grids)
    assert dask == here
    assert len(finished) == len(here.cells) == 4 + 2 + 2


def test_pgmpc_tune_on_a_dask_scheduler_writes_the_local_file(tmp_path, capsys, cluster):
    # three days of hourly prices with a daily swing: 96 half-hour steps after the horizon
    hours = ''.join(f'2024-01-0{1 + h // 24}T{h % 24:02d}:00:00+01:00,'
                    f'{60.0 + 40.0 * np.sin(h * np.pi / 12.0):.3f}\n' for h in range(72))
    prices = tmp_path / 'prices.csv'
    prices.write_text('timestamp,price\n' + hours)
    common = ['--prices', str(prices), '--price-scale', '0.01', '--forecast', 'perfect',
              '--quiet']
    assert tune_cli.main(common + ['--workers', '1', '-o', str(tmp_path / 'local.yaml')]) == 0
    local_out = capsys.readouterr().out
    assert tune_cli.main(common + ['--scheduler', cluster.scheduler_address,
                                   '-o', str(tmp_path / 'dask.yaml')]) == 0
    dask_out = capsys.readouterr().out
    local = (tmp_path / 'local.yaml').read_text()
    assert 'tau' in local and (tmp_path / 'dask.yaml').read_text() == local
    assert dask_out.replace('dask.yaml', 'local.yaml') == local_out


@pytest.mark.parametrize('address, words', [
    ('nonsense://nowhere', '--scheduler nonsense://nowhere: unknown address scheme'),
    ('tcp://', '--scheduler tcp://: no host'),
])
def test_a_bad_scheduler_address_is_one_line_and_status_2(tmp_path, capsys, address, words):
    pytest.importorskip('distributed')
    rc = sweep.main(['--taus', '0', '--rhos', '1', '--steps', '4', '--scheduler', address,
                     '--out-dir', str(tmp_path), '--quiet'])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert err.startswith(f'pgmpc_sweep: error: {words}') and '\n' not in err


def test_pgmpc_tune_bad_engine_flags_are_one_line_and_status_2(tmp_path, capsys):
    pytest.importorskip('distributed')
    prices = tmp_path / 'prices.csv'
    prices.write_text('timestamp,price\n' + ''.join(
        f'2024-01-0{1 + h // 24}T{h % 24:02d}:00:00+01:00,1.0\n' for h in range(72)))
    for flags, words in ((['--workers', '0'], '--workers must be >= 1, got 0'),
                         (['--scheduler', 'tcp://'], '--scheduler tcp://: no host')):
        rc = tune_cli.main(['--prices', str(prices), '-o', str(tmp_path / 't.yaml'), *flags])
        err = capsys.readouterr().err.strip()
        assert rc == 2 and err == f'pgmpc_tune: error: {words}', err
        assert not (tmp_path / 't.yaml').exists()


def test_without_dask_the_scheduler_flag_names_the_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, 'distributed', None)    # import distributed fails
    rc = sweep.main(['--taus', '0', '--rhos', '1', '--steps', '4', '--scheduler',
                     'tcp://127.0.0.1:8786', '--out-dir', str(tmp_path), '--quiet'])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert err == ('pgmpc_sweep: error: --scheduler needs dask.distributed: '
                   "pip install 'pgmpc_ros[dask]'")
