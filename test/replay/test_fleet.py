# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Bags on a Dask cluster: the serial run's bytes, a failed bag reported, the others done.

One :class:`distributed.LocalCluster` (2 single-threaded worker processes)
is started in this process; the tools are given its scheduler's address
(``--cluster tcp://...``), so every bag is a task on a worker process. The
independent truth is the serial run of the same tool on the same bags.
"""

from pathlib import Path

import pytest
from distributed import Client, get_task_stream, LocalCluster

from navprop_ros.cli.outages import main as outages_main
from navprop_ros.cli.replay import main as replay_main
from navprop_ros.cli.tune import main as tune_main
from navprop_ros.errors import ToolError
from navprop_ros.replay.fleet import Cluster, cluster_from_args, fleet_map, has_bokeh, JobFailure
from navprop_ros.sim.simulate import load_scenario, simulate

from cli_support import run_main as _run

ROOT = Path(__file__).resolve().parents[2]
SHORT = ROOT / 'test' / 'data' / 'short_scenario.yaml'
ROVER = ROOT / 'test' / 'data' / 'rover_slice'
ROVER_PARAMS = ROOT / 'config' / 'rover_datasheet.yaml'


@pytest.fixture(scope='module')
def cluster():
    """Start a small local cluster: 2 worker processes of one thread."""
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address='127.0.0.1:0') as local, Client(local) as client:
        yield local.scheduler_address, client


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    """Simulate two short bags (fixes, an INS output); make a directory that is no bag."""
    root = tmp_path_factory.mktemp('fleet')
    legs = {'trajectory': {'legs': [{'heading_deg': 30.0, 'speed_kt': 80.0,
                                     'duration_s': 150.0}]}}
    simulate(load_scenario(SHORT, legs), root / 'a')
    simulate(load_scenario(SHORT, dict(legs, seed=4)), root / 'b')
    (root / 'bad').mkdir()
    (root / 'bad' / 'bad.mcap').write_bytes(b'not an mcap file')
    return root


def _without_timing(text):
    return [line for line in text.splitlines() if not line.startswith('replay time:')]


def test_replay_on_the_cluster_is_the_serial_run_and_a_bad_bag_reported(cluster, bags,
                                                                        tmp_path):
    """Every bag a task on a worker; the good ones' outputs are the serial run's bytes."""
    address, client = cluster
    argv = [bags / 'a', bags / 'bad', bags / 'b']
    with get_task_stream(client) as stream:
        status, stdout, err = _run(replay_main, [*argv, '--out', tmp_path / 'dask',
                                                 '--cluster', address])
    assert status == 2, err
    ran = [task for task in stream.data if task['key'].startswith('navprop-')]
    assert len(ran) == 3 and all(task['worker'].startswith('tcp://') for task in ran)
    assert f'3 bags on the Dask scheduler at {address}' in err
    assert ('; dashboard http' in err) == has_bokeh()  # its pages need bokeh: no address without
    assert f'{bags / "bad"}: failed after' in err and '3 of 3 bags finished, 2 ok, 1 failed' in err
    assert f'navprop-replay: error: {bags / "bad"}: ' in err
    serial_status, serial_out, _ = _run(replay_main, [*argv, '--out', tmp_path / 'serial'])
    assert serial_status == 2 and stdout == serial_out and len(stdout.splitlines()) == 2
    for name in ('a', 'b'):
        dask_dir, serial_dir = tmp_path / 'dask' / name, tmp_path / 'serial' / name
        assert (dask_dir / 'budget.csv').read_bytes() == (serial_dir / 'budget.csv').read_bytes()
        assert _without_timing((dask_dir / 'summary.txt').read_text()) == \
            _without_timing((serial_dir / 'summary.txt').read_text())
        assert (dask_dir / 'budget.png').stat().st_size > 0
    assert (tmp_path / 'dask' / 'a' / 'budget.csv').read_bytes() != \
        (tmp_path / 'dask' / 'b' / 'budget.csv').read_bytes()
    assert not (tmp_path / 'dask' / 'bad' / 'budget.csv').exists()


def test_outages_on_the_cluster_are_the_serial_study(cluster, bags, tmp_path):
    """The rover's outage study on a worker: outages.csv and summary.txt as serial."""
    address, _ = cluster
    argv = [ROVER, bags / 'bad', '--params', ROVER_PARAMS, '--remap', 'imu:=/imu/data_raw',
            '--every', 30]
    status, stdout, err = _run(outages_main, [*argv, '--out', tmp_path / 'dask',
                                              '--cluster', address])
    assert status == 2 and f'navprop-outages: error: {bags / "bad"}' in err
    serial_status, serial_out, _ = _run(outages_main, [*argv, '--out', tmp_path / 'serial'])
    assert serial_status == 2 and stdout == serial_out and 'containment at 0.95' in stdout
    for name in ('outages.csv', 'summary.txt'):
        assert (tmp_path / 'dask' / 'rover_slice' / name).read_bytes() == \
            (tmp_path / 'serial' / 'rover_slice' / name).read_bytes()


def test_tune_combines_the_bags_statistics_from_the_cluster(cluster, bags):
    """Per-bag statistics as tasks, combined in the bags' order: the serial fit's report."""
    address, _ = cluster
    argv = [bags / 'a', bags / 'b']
    status, stdout, err = _run(tune_main, [*argv, '--cluster', address])
    serial = _run(tune_main, argv)
    assert (status, stdout) == serial[:2] and '2 of 2 bags finished, 2 ok' in err
    one = _run(tune_main, [bags / 'a'])
    assert one[1].splitlines()[0] != stdout.splitlines()[0]  # both bags' fixes were used
    status, _, err = _run(tune_main, [*argv, bags / 'bad', '--cluster', address])
    assert status == 2 and '1 of 3 bags failed, nothing fitted' in err


def _broken(job):
    raise ValueError(f'bug in {job}')


def test_a_failing_job_is_reported_with_its_traceback_and_the_others_finish():
    """Not a bad input: a JobFailure (exit status 1) with the traceback; the rest run."""
    outcomes = fleet_map(_broken, ['x'], Cluster(), labels=['bags/x'])
    failure = outcomes[0]
    assert isinstance(failure, JobFailure) and failure.exit_status == 1
    assert str(failure) == 'bags/x: ValueError: bug in x' and '_broken' in failure.details
    assert fleet_map(str.upper, ['a', 'b'], Cluster(), labels=['a', 'b']) == ['A', 'B']


@pytest.mark.parametrize('spec,jobs,message', [
    ('local:0', 1, 'local:N needs N >= 1'), ('local:x', 1, 'local:N needs N >= 1'),
    ('8786', 1, 'expected local:N or a Dask scheduler address'),
    ('local:2', 2, 'give one of them'), (None, 0, '--jobs 0: must be at least 1')])
def test_bad_cluster_specs_are_refused(spec, jobs, message):
    """A --cluster that is neither local:N nor an address, or with --jobs, is bad usage."""
    with pytest.raises(ToolError, match=message):
        cluster_from_args(spec, jobs)


def test_cluster_specs():
    """local:N and addresses; --jobs N is the process pool."""
    assert cluster_from_args('local:3', 1) == Cluster('local', 3)
    assert cluster_from_args('tcp://10.0.0.2:8786', 1) == Cluster('address', 1,
                                                                  'tcp://10.0.0.2:8786')
    assert cluster_from_args(None, 2) == Cluster('pool', 2)
    assert cluster_from_args(None, 1) == Cluster()
