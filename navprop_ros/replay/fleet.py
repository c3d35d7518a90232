# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Many bags, one job each: serially, in a process pool, or on a Dask cluster.

:func:`fleet_map` runs a per-bag job function over a list of jobs and
returns, in the jobs' order, each job's result or the error that stopped it;
where it runs is a :class:`Cluster` (:func:`parse_cluster` reads
``--cluster SPEC``, :func:`cluster_from_args` adds ``--jobs N``):

- ``serial``: one after the other in this process (``--jobs 1``, the
  default);
- ``pool``: a :class:`concurrent.futures.ProcessPoolExecutor` of N
  processes on this machine (what ``--jobs N`` runs);
- ``local:N``: a :class:`distributed.LocalCluster` started for the run,
  N single-threaded worker processes (``processes=True``,
  ``threads_per_worker=1``);
- ``tcp://HOST:PORT`` (any Dask scheduler address): a running scheduler and
  its workers, which must have navprop_ros installed and see the bags and
  ``--out`` at the same paths (a shared file system): each worker writes its
  bag's outputs itself, as the serial run does.

Each job is one task and a task holds one bag (a worker runs one task at a
time: one thread), so a worker needs the memory of one serial replay. The
job function is the serial run's own (module-level, so that it pickles by
name), so no output depends on where it ran. A bad input
(:class:`~navprop_ros.errors.ToolError`) stops its own job only and comes
back as that error; any other exception, or a worker lost under its job,
comes back as a :class:`JobFailure` (exit status 1, with the traceback).
Out of the pool and the cluster, a progress line per finished job and the
count of finished ones go to ``say`` (and the Dask dashboard's address when
there is one: a local cluster's dashboard needs bokeh, which is not a
dependency; without it the address is not shown).
"""

import importlib.util
import logging
import re
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import as_completed, Future, ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, TypeVar

from navprop_ros.errors import ToolError

__all__ = ['Cluster', 'JobFailure', 'parse_cluster', 'cluster_from_args', 'fleet_map',
           'CLUSTER_HELP', 'failure_status', 'run_job', 'has_bokeh']

J = TypeVar('J')
R = TypeVar('R')

#: the help of ``--cluster`` (every tool that takes it)
CLUSTER_HELP = ('run the bags on Dask: local:N starts a local cluster of N single-threaded '
                'worker processes; tcp://HOST:PORT uses a running scheduler (its workers need '
                'navprop_ros and the same paths to the bags and --out)')
_ADDRESS = re.compile(r'^(tcp|tls|inproc|ucx|ws|wss)://\S+$')


@dataclass(frozen=True)
class Cluster:
    """Where the jobs run.

    Attributes
    ----------
    kind : str
        ``'serial'``, ``'pool'`` (a process pool), ``'local'`` (a Dask
        LocalCluster started for the run) or ``'address'`` (a running Dask
        scheduler).
    workers : int
        Processes of the pool or the local cluster (1 otherwise).
    address : str or None
        The scheduler's address (``'address'`` only).
    """

    kind: str = 'serial'
    workers: int = 1
    address: str | None = None

    def describe(self) -> str:
        """Return where the jobs run, for the first progress line."""
        if self.kind == 'pool':
            return f'a process pool of {self.workers}'
        if self.kind == 'local':
            return f'a Dask LocalCluster of {self.workers} single-threaded workers'
        if self.kind == 'address':
            return f'the Dask scheduler at {self.address}'
        return 'this process'


class JobFailure(Exception):
    """A job stopped by something other than a bad input: a bug or a lost worker.

    Parameters
    ----------
    label : str
        The job's bag.
    error : str
        The exception's type and message.
    details : str
        Its traceback (or the scheduler's account of the lost worker).
    """

    exit_status = 1

    def __init__(self, label: str, error: str, details: str = '') -> None:
        super().__init__(label, error, details)
        self.label = label
        self.error = error
        self.details = details

    def __str__(self) -> str:
        return f'{self.label}: {self.error}'


def parse_cluster(spec: str) -> Cluster:
    """Return the :class:`Cluster` of ``--cluster SPEC``.

    Raises
    ------
    ToolError
        ``SPEC`` is neither ``local:N`` (N >= 1) nor a scheduler address
        (``tcp://HOST:PORT``).
    """
    if spec.startswith('local:'):
        count = spec[len('local:'):]
        if not count.isdigit() or int(count) < 1:
            raise ToolError(f'--cluster {spec}: local:N needs N >= 1 worker processes')
        return Cluster('local', int(count))
    if _ADDRESS.match(spec):
        return Cluster('address', 1, spec)
    raise ToolError(f'--cluster {spec}: expected local:N or a Dask scheduler address '
                    f'(tcp://HOST:PORT)')


def cluster_from_args(spec: str | None, jobs: int) -> Cluster:
    """Return where to run from ``--cluster`` and ``--jobs``.

    ``--jobs N`` is the process pool (on one machine it starts faster than
    a local Dask cluster for the same throughput: ``bench/fleet.py``).

    Raises
    ------
    ToolError
        ``--jobs`` below 1, both options given, or a bad ``--cluster``.
    """
    if jobs < 1:
        raise ToolError(f'--jobs {jobs}: must be at least 1')
    if spec is not None:
        if jobs != 1:
            raise ToolError(f'--cluster {spec} and --jobs {jobs}: give one of them')
        return parse_cluster(spec)
    return Cluster('pool', jobs) if jobs > 1 else Cluster()


def failure_status(outcome: object) -> int:
    """Return the exit status of a job's outcome: 0 for a result, else its error's."""
    if isinstance(outcome, (ToolError, JobFailure)):
        return int(outcome.exit_status)
    return 0


def run_job(fn: Callable[[J], R], job: J, label: str) -> tuple[R | ToolError | JobFailure, float]:
    """Run one job (the task every engine runs); return its outcome and its seconds.

    A :class:`~navprop_ros.errors.ToolError` comes back as it is, any other
    exception as a :class:`JobFailure`; Ctrl-C is not caught.
    """
    started = time.perf_counter()
    outcome: R | ToolError | JobFailure
    try:
        outcome = fn(job)
    except ToolError as exc:
        outcome = exc
    except Exception as exc:  # the others' jobs go on: this one is reported with its traceback
        outcome = JobFailure(label, f'{type(exc).__name__}: {exc}', traceback.format_exc())
    return outcome, time.perf_counter() - started


class _Progress:
    """The per-job lines and the count of finished jobs."""

    def __init__(self, total: int, say: Callable[[str], None] | None) -> None:
        self.total = total
        self.done = 0
        self.failed = 0
        self.say = say

    def finished(self, label: str, outcome: object, seconds: float) -> None:
        self.done += 1
        if failure_status(outcome):
            self.failed += 1
            what = f'failed after {seconds:.1f} s: {outcome}'
        else:
            what = f'done in {seconds:.1f} s'
        if self.say is not None:
            self.say(f'[{self.done}/{self.total}] {label}: {what}')

    def close(self) -> None:
        if self.say is not None:
            self.say(f'{self.done} of {self.total} bags finished, {self.done - self.failed} '
                     f'ok, {self.failed} failed')


def fleet_map(fn: Callable[[J], R], jobs: Sequence[J], cluster: Cluster, *,
              labels: Sequence[str], say: Callable[[str], None] | None = None
              ) -> list[R | ToolError | JobFailure]:
    """Run ``fn`` over ``jobs`` where ``cluster`` says; return the outcomes in order.

    Parameters
    ----------
    fn : callable
        The per-bag job function: module-level (it is pickled by name) and
        writing its outputs itself.
    jobs : sequence
        Picklable jobs.
    cluster : Cluster
        Where to run.
    labels : sequence of str
        Each job's name in the progress lines (its bag).
    say : callable, optional
        Takes each progress line (not used by the serial run).

    Returns
    -------
    list
        Per job: ``fn``'s result, the :class:`~navprop_ros.errors.ToolError`
        it raised, or a :class:`JobFailure`.
    """
    if cluster.kind == 'serial' or (cluster.kind == 'pool' and len(jobs) < 2):
        return [run_job(fn, job, label)[0] for job, label in zip(jobs, labels)]
    progress = _Progress(len(jobs), say)
    outcomes: list[R | ToolError | JobFailure | None] = [None] * len(jobs)
    if cluster.kind == 'pool':
        with ProcessPoolExecutor(max_workers=min(cluster.workers, len(jobs))) as pool:
            if say is not None:
                say(f'{len(jobs)} bags on {cluster.describe()}')
            futures = {pool.submit(run_job, fn, job, label): k
                       for k, (job, label) in enumerate(zip(jobs, labels))}
            for future in as_completed(futures):
                k = futures[future]
                outcomes[k] = _pool_outcome(future, labels[k], progress)
    else:
        with _dask_client(cluster) as client:
            if say is not None:
                say(f'{len(jobs)} bags on {cluster.describe()}{_dashboard(client, cluster)}')
            _dask_map(client, fn, jobs, labels, outcomes, progress)
    progress.close()
    return [outcome for outcome in outcomes if outcome is not None]


def _pool_outcome(future: 'Future[Any]', label: str,
                  progress: _Progress) -> Any:
    try:
        outcome, seconds = future.result()
    except Exception as exc:  # a worker process died under its job (BrokenProcessPool)
        outcome, seconds = JobFailure(label, f'{type(exc).__name__}: {exc}'), 0.0
    progress.finished(label, outcome, seconds)
    return outcome


@contextmanager
def _dask_client(cluster: Cluster) -> Iterator[Any]:
    """Yield a Dask client: of a LocalCluster started here, or of a running scheduler."""
    import dask
    from distributed import Client, LocalCluster
    if cluster.kind == 'address':
        try:
            client = Client(cluster.address, timeout='10s')  # type: ignore[no-untyped-call]
        except OSError as exc:
            raise ToolError(f'--cluster {cluster.address}: no Dask scheduler answers: '
                            f'{exc}') from None
        with client:
            yield client
        return
    # a port of its own (never a warning that 8787 is taken; the dashboard's pages need bokeh);
    # no statistical profiler in the workers: sampling the replay's stack cost 25 % of its CPU;
    # workers forked from this process start with numpy, rosbags and the package imported:
    # spawned, each of the 2 nannies and 2 workers imported them again (3.4 s of CPU against
    # 10.5 s of replay for 8 20-min bags; bench/fleet.py went from 1.34x to 1.83x)
    with dask.config.set({'distributed.worker.profile.enabled': False,
                          'distributed.worker.multiprocessing-method': 'fork'}):
        local = LocalCluster(n_workers=cluster.workers,  # type: ignore[no-untyped-call]
                             threads_per_worker=1, processes=True,
                             dashboard_address='127.0.0.1:0', silence_logs=logging.ERROR)
    with local, Client(local) as client:  # type: ignore[no-untyped-call]
        yield client


def has_bokeh() -> bool:
    """Return whether bokeh, which the Dask dashboard's pages need, is importable here."""
    return importlib.util.find_spec('bokeh') is not None


def _dashboard(client: Any, cluster: Cluster) -> str:
    """Return ``'; dashboard URL'`` when the scheduler serves a dashboard, else nothing.

    The scheduler's HTTP server answers without bokeh too, with no
    dashboard: the address is shown only where bokeh is installed (here for
    a local cluster, on the scheduler's machine for a running one).
    """
    try:
        served = has_bokeh() if cluster.kind == 'local' else client.run_on_scheduler(has_bokeh)
    except Exception:  # a scheduler that runs no client's function: say nothing of it
        served = False
    services = client.scheduler_info().get('services', {})
    return f'; dashboard {client.dashboard_link}' if served and 'dashboard' in services else ''


def _dask_map(client: Any, fn: Callable[[J], R], jobs: Sequence[J], labels: Sequence[str],
              outcomes: list[Any], progress: _Progress) -> None:
    """Submit one task per job; fill ``outcomes`` as they finish."""
    from distributed import as_completed as dask_completed
    futures = [client.submit(run_job, fn, job, label, key=f'navprop-{k}-{label}', pure=False)
               for k, (job, label) in enumerate(zip(jobs, labels))]
    index = {future.key: k for k, future in enumerate(futures)}
    for future in dask_completed(futures):  # type: ignore[no-untyped-call]
        k = index[future.key]
        try:
            outcome, seconds = future.result()
        except Exception as exc:  # the worker was lost under it (KilledWorker) or similar
            outcome, seconds = JobFailure(labels[k], f'{type(exc).__name__}: {exc}'), 0.0
        future.release()
        outcomes[k] = outcome
        progress.finished(labels[k], outcome, seconds)
