"""``navprop-replay``: run the budget over recorded bags, offline or live.

Offline (the default) each bag is read in log-time order and every message
of a routed input topic goes through the node's own pipeline,
:class:`~navprop_ros.msgconv.InputRouter` into
:class:`~navprop_ros.core.budget.BudgetEngine`, with the same parameters
file (:func:`navprop_ros.params.load_params_file`) and the same remap syntax
(``--remap imu:=/imu/data``); the receive time is the bag's log time. Per bag
it writes into ``--out`` (one subdirectory per bag when there are several):

- ``outputs/``: an MCAP rosbag2 with the node's output topics, types and
  stamps (``/navprop/covariance``, ``/navprop/horizontal_error``,
  ``/navprop/error_bound``, ``/navprop/time_to_update``,
  ``/navprop/update_needed``, ``/diagnostics``);
- ``budget.csv``: time, radius, bound, forecast, alert and each term's 1-sigma
  contribution, fixed formatting (byte-identical for the same bag and
  parameters);
- ``summary.txt``: message accounting (every message read is processed or
  rejected with its reason), engine counters, budget figures and, when the
  bag has reference fixes and an INS output (``--remap ins:=TOPIC``, default
  ``/ins/fix``), the consistency statistics
  (:mod:`navprop_ros.tools.consistency`);
- ``budget.png``: the radius stacked by source group, the bound, fixes and
  alerts.

``--live`` publishes the bag instead, on its topics (after remapping) with
``/clock``, for a running node (:mod:`navprop_ros.tools.live`).

Exit status: 0 on success, 2 for a bad input (the message names it; a
truncated bag still writes the outputs of the prefix it read), 130 after
Ctrl-C (the outputs of what was done are valid).
"""

import argparse
import io
import math
import shutil
import sys
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from navprop_ros.core.budget import BudgetEngine
from navprop_ros.core.errors import ConfigError
from navprop_ros.core.interleave import Interleaved
from navprop_ros.core.results import FeedResult, Snapshot
from navprop_ros.diagnostics import budget_status
from navprop_ros.msgconv import decode_imu_cdr, ImuBatch, InputRouter, pose_covariance36, \
    seconds_to_sec_nanosec
from navprop_ros.params import defaults, engine_config, load_params_file, validate
from navprop_ros.tools.bagio import Bag, check_roles, EXTRA_NAMES, parse_remaps, role_topics, \
    roles_by_topic, TYPESTORE
from navprop_ros.tools.consistency import ConsistencyResult, Epoch, evaluate
from navprop_ros.tools.errors import NoHeadingError, OutputPathError, ParamsError, ToolError
from navprop_ros.tools.reference import fix_record, FixRecord, InsTrack

__all__ = ['main', 'main_exit', 'replay_bag', 'ReplayResult', 'load_params', 'make_pipeline',
           'OUTPUT_TOPICS', 'safe_output_dir', 'output_dirs']

#: the node's output topics and types
OUTPUT_TOPICS = {
    '/navprop/covariance': 'geometry_msgs/msg/PoseWithCovarianceStamped',
    '/navprop/horizontal_error': 'std_msgs/msg/Float64',
    '/navprop/error_bound': 'std_msgs/msg/Float64',
    '/navprop/time_to_update': 'std_msgs/msg/Float64',
    '/navprop/update_needed': 'std_msgs/msg/Bool',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}
_T = TYPESTORE.types
#: IMU messages decoded and fed at once, at most
_BATCH = 4096


def load_params(path: Path | None) -> dict[str, Any]:
    """Return validated parameters from a file (or the defaults); ParamsError if bad."""
    try:
        if path is None:
            return validate(defaults())
        return load_params_file(Path(path))
    except ConfigError as exc:
        raise ParamsError(f'parameters: {exc}') from None


def make_pipeline(params: dict[str, Any]) -> tuple[BudgetEngine, InputRouter]:
    """Build the engine and router exactly as the node does (``model: full`` included)."""
    try:
        engine = BudgetEngine(engine_config(params))
    except ConfigError as exc:
        raise ParamsError(f'parameters: {exc}') from None
    return engine, InputRouter(engine, params)


def safe_output_dir(out: Path, name: str | None = None) -> Path:
    """Return ``out`` (or ``out/name``), refusing ``..`` components that escape it."""
    out = Path(out)
    if '..' in out.parts:
        raise OutputPathError(f'--out {out}: a path with .. is refused; name the directory '
                              f'directly')
    if name is None:
        return out
    target = (out / name).resolve()
    if out.resolve() not in target.parents:
        raise OutputPathError(f'{name}: output path escapes --out {out}')
    return out / name


def output_dirs(out: Path, bags: list[Path]) -> list[Path]:
    """Return the output directory of each bag: ``out`` itself for one bag."""
    if len(bags) == 1:
        return [safe_output_dir(out)]
    names: list[str] = []
    for bag in bags:
        stem = Path(bag).name
        for suffix in ('.mcap', '.db3', '.bag'):
            stem = stem.removesuffix(suffix)
        stem = stem or 'bag'
        name, k = stem, 2
        while name in names:
            name, k = f'{stem}_{k}', k + 1
        names.append(name)
    return [safe_output_dir(out, name) for name in names]


# -- outputs -----------------------------------------------------------------------------
def _time_msg(stamp_s: float):
    sec, nanosec = seconds_to_sec_nanosec(stamp_s)
    return _T['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec)


class OutputBag:
    """The node's outputs, written to an MCAP rosbag2 (valid after :meth:`close`)."""

    def __init__(self, path: Path, frame_id: str, *, threshold_m: float,
                 use_envelope: bool) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.rosbag2.writer import CompressionFormat, CompressionMode
        if path.exists():
            if not (path / 'metadata.yaml').is_file():
                raise OutputPathError(f'{path}: exists and is not an output bag; not replacing')
            shutil.rmtree(path)
        self.frame_id = frame_id
        self.threshold_m = threshold_m
        self.use_envelope = use_envelope
        self.writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self.writer.open()
        self.conns = {topic: self.writer.add_connection(topic, msgtype, typestore=TYPESTORE)
                      for topic, msgtype in OUTPUT_TOPICS.items()}
        self.count = 0

    def _put(self, topic: str, ns: int, msg) -> None:
        self.writer.write(self.conns[topic], ns,
                          TYPESTORE.serialize_cdr(msg, OUTPUT_TOPICS[topic]))
        self.count += 1

    def write(self, snap: Snapshot) -> None:
        """Write the six outputs of one snapshot, stamped and logged at its time."""
        sec, nanosec = seconds_to_sec_nanosec(snap.stamp_s)
        ns = sec * 1_000_000_000 + nanosec
        stamp = _time_msg(snap.stamp_s)
        header = _T['std_msgs/msg/Header'](stamp=stamp, frame_id=self.frame_id)
        pose = _T['geometry_msgs/msg/Pose'](
            position=_T['geometry_msgs/msg/Point'](x=0.0, y=0.0, z=0.0),
            orientation=_T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0))
        cov = _T['geometry_msgs/msg/PoseWithCovariance'](
            pose=pose, covariance=np.array(pose_covariance36(snap), dtype=np.float64))
        self._put('/navprop/covariance', ns,
                  _T['geometry_msgs/msg/PoseWithCovarianceStamped'](header=header, pose=cov))
        f64 = _T['std_msgs/msg/Float64']
        self._put('/navprop/horizontal_error', ns, f64(data=float(snap.radius_m)))
        self._put('/navprop/error_bound', ns, f64(data=float(snap.bound_m)))
        self._put('/navprop/time_to_update', ns, f64(data=float(snap.time_to_update_s)))
        self._put('/navprop/update_needed', ns, _T['std_msgs/msg/Bool'](data=bool(
            snap.update_needed)))
        self._put('/diagnostics', ns, _T['diagnostic_msgs/msg/DiagnosticArray'](
            header=_T['std_msgs/msg/Header'](stamp=stamp, frame_id=''),
            status=[self._status(snap)]))

    def _status(self, snap: Snapshot):
        report = budget_status(snap, threshold_m=self.threshold_m,
                               use_envelope=self.use_envelope)
        kv = _T['diagnostic_msgs/msg/KeyValue']
        return _T['diagnostic_msgs/msg/DiagnosticStatus'](
            level=report.level, name=report.name, message=report.message,
            hardware_id=report.hardware_id,
            values=[kv(key=k, value=v) for k, v in report.values])

    def close(self) -> None:
        """Finish the bag (footer, index, metadata.yaml)."""
        self.writer.close()


def _fmt(x: float) -> str:
    return format(float(x), '.9g')


class _Series:
    """Per-snapshot rows for the CSV and the plot."""

    def __init__(self, term_names: tuple[str, ...] | None) -> None:
        self.term_names = term_names
        self.buffer = io.StringIO()
        self.rows: list[tuple] = []

    def add(self, snap: Snapshot) -> None:
        if self.term_names is None:
            self.term_names = tuple(snap.terms)
            self.buffer.write(','.join(['time_s', 'radius_m', 'bound_m', 'time_to_update_s',
                                        'update_needed'] + [f'{n}_m' for n in self.term_names])
                              + '\n')
        self.buffer.write(','.join([format(snap.stamp_s, '.6f'), _fmt(snap.radius_m),
                                    _fmt(snap.bound_m), _fmt(snap.time_to_update_s),
                                    '1' if snap.update_needed else '0']
                                   + [_fmt(snap.terms[n]) for n in self.term_names]) + '\n')
        self.rows.append((snap.stamp_s, snap.radius_m, snap.bound_m, snap.update_needed,
                          snap.groups))


# -- one bag -----------------------------------------------------------------------------
@dataclass
class ReplayResult:
    """What a replay of one bag did (picklable, for the process pool).

    Attributes
    ----------
    bag : str
        Bag path.
    out_dir : str
        Output directory.
    read : int
        Input messages read (routed topics).
    processed : int
        Messages the engine accepted.
    rejected : Counter
        Rejected messages by ``<input>.<reason>``.
    snapshots : int
        Snapshots (publish ticks) written.
    counters : dict
        The engine's counters.
    consistency : ConsistencyResult or None
        When the bag has a reference.
    stopped : str or None
        Where a truncated or corrupt bag stopped.
    interrupted : bool
        Ctrl-C stopped the replay.
    line : str
        The one-line summary.
    """

    bag: str
    out_dir: str
    read: int = 0
    processed: int = 0
    rejected: Counter = field(default_factory=Counter)
    snapshots: int = 0
    counters: dict = field(default_factory=dict)
    consistency: ConsistencyResult | None = None
    stopped: str | None = None
    interrupted: bool = False
    line: str = ''
    reference_read: int = 0


def replay_bag(bag_path: Path, params: dict[str, Any], remaps: dict[str, str], out_dir: Path,
               *, params_name: str = 'defaults', progress: bool = False,
               write_outputs: bool = True, batch_imu: bool = True) -> ReplayResult:
    """Replay one bag through the node's pipeline and write its outputs.

    Parameters
    ----------
    bag_path : Path
        The bag.
    params : dict
        Validated parameters.
    remaps : dict
        Name to topic (:func:`navprop_ros.tools.bagio.parse_remaps`).
    out_dir : Path
        Output directory (created).
    params_name : str
        Shown in the summary.
    progress : bool
        Show a tqdm progress bar.
    write_outputs : bool
        Write the bag, CSV, summary and plot (False for benchmarks).
    batch_imu : bool
        Decode and feed runs of IMU messages as arrays (False: one by one,
        as the node does; the results are identical).

    Returns
    -------
    ReplayResult
        Accounting and figures.

    Raises
    ------
    ToolError
        For a bad bag, topic or type (before any output is written).
    """
    started = time.perf_counter()
    result = ReplayResult(bag=str(bag_path), out_dir=str(out_dir))
    engine, router = make_pipeline(params)
    with Bag(bag_path) as bag:
        roles = router.roles()
        topics = role_topics(roles, remaps)
        check_roles(bag, topics, remapped=set(remaps) & set(roles))
        source = params['heading.source']
        if source in ('topic', 'odom'):
            role = 'heading' if source == 'topic' else 'odom'
            if topics[role] not in bag.topics:
                raise NoHeadingError(
                    f'{bag.path}: no heading: heading.source is {source} but topic '
                    f'{topics[role]} is not in the bag; set heading.source: imu (IMU '
                    f'orientation) or --remap {role}:=TOPIC')
        ins_topic = remaps.get('ins', EXTRA_NAMES['ins'])
        with_reference = ins_topic in bag.topics and topics['fix'] in bag.topics
        if with_reference:
            check_roles(bag, {'ins': ins_topic}, remapped=(),
                        expected={'ins': 'sensor_msgs/msg/NavSatFix'})
        by_topic = roles_by_topic(topics, bag.topics)
        read_topics = set(by_topic) | ({ins_topic} if with_reference else set())
        total = sum(bag.topics[t].count for t in by_topic)
        out_dir = Path(out_dir)
        if write_outputs:
            out_dir.mkdir(parents=True, exist_ok=True)
            outputs = OutputBag(out_dir / 'outputs', params['frame_id'],
                                threshold_m=params['alert.threshold_m'],
                                use_envelope=params['alert.use_envelope'])
        series = _Series(None)
        rejected: Counter = Counter()
        fixes: list[tuple[FixRecord, Snapshot | None]] = []
        ins = InsTrack()
        fix_times: list[float] = []
        last_snap: Snapshot | None = None
        read = processed = 0
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=total, unit='msg', desc=Path(bag_path).name, leave=False)
        feed = router.feed
        deserialize = bag.deserialize

        def emit(snaps: list[Snapshot]) -> None:
            nonlocal last_snap
            for snap in snaps:
                series.add(snap)
                if write_outputs:
                    outputs.write(snap)
            if snaps:
                last_snap = snaps[-1]

        def handle(topic: str, t_ns: int, msg) -> list[Snapshot]:
            nonlocal read, processed
            receive = t_ns * 1e-9
            out: list[Snapshot] = []
            if topic == ins_topic and with_reference and topic not in by_topic:
                ins.add(t_ns, msg)
                result.reference_read += 1
                return out
            for role in by_topic[topic]:
                read += 1
                was_started = engine.started
                try:
                    fed = feed(role, msg, receive)
                except (ValueError, ArithmeticError, AttributeError) as exc:
                    fed = engine.reject(role, 'conversion_error', str(exc))
                processed += fed.accepted
                rejected.update(fed.rejected)
                snaps = list(fed.snapshots)
                if fed.accepted and role == 'fix':
                    fix_times.append(receive)
                    if was_started and with_reference:
                        pre = snaps[-1] if snaps else (out[-1] if out else last_snap)
                        fixes.append((fix_record(msg, receive,
                                                 engine.config.fix_default_sigma_m), pre))
                out += snaps
            return out

        # consecutive CDR IMU messages are decoded and fed as arrays: the same
        # numbers as one by one (test_replay checks), several times faster.
        # Inputs without a header, taken at the engine's clock, go inside the
        # run where they arrived; any other input ends the run.
        imu_topic = topics['imu']
        fast_imu = batch_imu and not bag.is_ros1 and by_topic.get(imu_topic) == ['imu']
        headerless = {t for t, roles in by_topic.items()
                      if router.use_header and roles and all(
                          r in ('heading', 'speed') for r in roles)}
        pending: list[bytes] = []
        pending_ns: list[int] = []
        interleave: list[tuple[int, int, float]] = []

        def account(fed: FeedResult, inputs: int) -> None:
            nonlocal read, processed
            read += inputs
            processed += fed.accepted
            rejected.update(fed.rejected)

        def add_interleaved(topic: str, msg) -> None:
            for role in by_topic[topic]:
                try:
                    interleave.append((len(pending), *router.interleaved_value(role, msg)))
                except (ValueError, ArithmeticError, AttributeError) as exc:
                    account(engine.reject(role, 'conversion_error', str(exc)), 1)

        def flush() -> None:
            if not pending:
                return
            batch = decode_imu_cdr(pending)
            if batch is None:  # not one CDR layout: deserialised one by one
                batch = ImuBatch.from_messages(
                    [deserialize(raw, 'sensor_msgs/msg/Imu') for raw in pending])
            fed = router.feed_imu_batch(batch, np.array(pending_ns, dtype=np.int64) * 1e-9,
                                        Interleaved.of(interleave))
            account(fed, len(batch) + len(interleave))
            emit(list(fed.snapshots))
            pending.clear()
            pending_ns.clear()
            interleave.clear()

        progress_at = 2000
        try:
            for topic, msgtype, t_ns, raw in bag.raw_messages(read_topics):
                if fast_imu and topic == imu_topic:
                    pending.append(raw)
                    pending_ns.append(t_ns)
                    if len(pending) >= _BATCH:
                        flush()
                elif pending and topic in headerless and msgtype == 'std_msgs/msg/Float64' \
                        and math.isfinite(engine.now):
                    add_interleaved(topic, deserialize(raw, msgtype))
                else:
                    flush()
                    emit(handle(topic, t_ns, deserialize(raw, msgtype)))
                if bar is not None and read >= progress_at:
                    bar.update(read - bar.n)
                    progress_at = read + 2000
            flush()
        except KeyboardInterrupt:
            result.interrupted = True
        finally:
            if bar is not None:
                bar.close()
            if write_outputs:
                outputs.close()
        if bag.stopped is not None:
            result.stopped = bag.stopped.describe()
    result.read = read
    result.processed = processed
    result.rejected = rejected
    result.snapshots = len(series.rows)
    result.counters = dict(sorted(engine.counters.items()))
    if with_reference:
        epochs = _epochs(fixes, ins, params)
        result.consistency = evaluate(epochs, params['alert.probability'])
    result.line = _line(result, series)
    if write_outputs:
        (out_dir / 'budget.csv').write_text(series.buffer.getvalue())
        (out_dir / 'summary.txt').write_text(
            _summary(result, bag_path, params_name, topics, by_topic, series,
                     time.perf_counter() - started))
        _plot(out_dir / 'budget.png', series, fix_times, Path(bag_path).name)
    return result


def _epochs(fixes: list[tuple[FixRecord, Snapshot | None]], ins: InsTrack,
            params) -> list[Epoch]:
    """Pair each fix with the INS output at its time and the budget just before it."""
    out = []
    period = 1.0 / params['publish_rate_hz']
    for fix, snap in fixes:
        if snap is None or fix.stamp_s - snap.stamp_s > period + 1e-6:
            continue
        error = ins.error_at(fix)
        if error is not None:
            out.append(Epoch(fix.stamp_s, error, snap.cov_pos[:2, :2] + fix.cov_m2[:2, :2]))
    return out


def _line(result: ReplayResult, series: _Series) -> str:
    radii = [r[1] for r in series.rows]
    alerts = sum(1 for r in series.rows if r[3])
    parts = [f'{result.bag}: {result.read} messages ({result.processed} processed, '
             f'{sum(result.rejected.values())} rejected), {result.snapshots} snapshots']
    if radii:
        parts.append(f'radius final {radii[-1]:.1f} m max {max(radii):.1f} m')
    parts.append(f'alert ticks {alerts}')
    if result.consistency is not None and result.consistency.epochs:
        parts.append(f'containment {100 * result.consistency.containment:.1f}% '
                     f'mean NEES {result.consistency.mean_nees:.2f}')
    if result.stopped:
        parts.append('TRUNCATED: ' + result.stopped)
    if result.interrupted:
        parts.append('INTERRUPTED')
    return '; '.join(parts)


def _summary(result: ReplayResult, bag_path, params_name, topics, by_topic, series,
             elapsed: float) -> str:
    lines = [f'bag: {bag_path}', f'parameters: {params_name}', 'inputs:']
    for role, topic in topics.items():
        lines.append(f'  {role}: {topic}' + ('' if topic in by_topic else ' (not in bag)'))
    rejected = sum(result.rejected.values())
    unfinished = result.read - result.processed - rejected
    lines.append(f'messages read: {result.read} = processed {result.processed} + rejected '
                 f'{rejected}' + (f' + cut by Ctrl-C {unfinished}' if unfinished else ''))
    for key, count in sorted(result.rejected.items()):
        lines.append(f'  rejected {key}: {count}')
    if result.reference_read:
        lines.append(f'reference (INS output) messages read: {result.reference_read}')
    lines.append('engine counters: ' + ', '.join(f'{k}={v}' for k, v in result.counters.items()))
    rows = series.rows
    lines.append(f'snapshots: {len(rows)}')
    if rows:
        radii = [r[1] for r in rows]
        bounds = [r[2] for r in rows]
        lines.append(f'time: {rows[0][0]:.3f} s to {rows[-1][0]:.3f} s '
                     f'({rows[-1][0] - rows[0][0]:.1f} s)')
        lines.append(f'radius: final {radii[-1]:.3f} m, max {max(radii):.3f} m')
        lines.append(f'bound: final {bounds[-1]:.3f} m, max {max(bounds):.3f} m')
        first = next((r[0] for r in rows if r[3]), None)
        lines.append('alert: ' + ('never raised' if first is None else
                                  f'first raised at {first:.3f} s, '
                                  f'{sum(1 for r in rows if r[3])} ticks raised'))
    if result.consistency is not None:
        lines.append(result.consistency.describe())
    if result.stopped:
        lines.append('TRUNCATED: ' + result.stopped)
    if result.interrupted:
        lines.append('INTERRUPTED: the outputs cover the messages read before Ctrl-C')
    lines.append(f'replay time: {elapsed:.2f} s')
    return '\n'.join(lines) + '\n'


def _plot(path: Path, series: _Series, fix_times: list[float], title: str) -> None:
    # the object API with the Agg canvas: no pyplot state, and a third less import time
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(9, 4.8), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    rows = series.rows
    if rows:
        t0 = rows[0][0]
        t = np.array([r[0] - t0 for r in rows]) / 60.0
        radius = np.array([r[1] for r in rows])
        bound = np.array([r[2] for r in rows])
        groups = sorted({g for r in rows for g in r[4]})
        var = np.array([[r[4].get(g, 0.0) ** 2 for g in groups] for r in rows])
        total = var.sum(axis=1)
        share = np.divide(var, total[:, None], out=np.zeros_like(var), where=total[:, None] > 0)
        ax.stackplot(t, (share * radius[:, None]).T, labels=groups, alpha=0.8)
        top = max(float(radius.max()), 1e-9) * 1.25
        ax.set_ylim(0.0, top)
        if fix_times:
            ft = (np.array(fix_times) - t0) / 60.0
            ax.plot(ft, np.full(ft.size, 0.02 * top), '|', color='tab:green', ms=8,
                    label='fix')
        alert = np.array([r[3] for r in rows])
        if alert.any():
            ax.fill_between(t, 0, top, where=alert, color='red', alpha=0.12, step='post',
                            label='update needed')
        twin = ax.twinx()
        twin.plot(t, bound, 'k--', lw=1.2, label='Schuler envelope bound')
        twin.set_ylabel('Schuler envelope bound, m')
        twin.set_ylim(0.0, max(float(bound.max()), 1e-9) * 1.1)
        handles, labels = ax.get_legend_handles_labels()
        more, more_labels = twin.get_legend_handles_labels()
        ax.legend(handles + more, labels + more_labels, loc='upper left', fontsize=8)
    else:
        ax.text(0.5, 0.5, 'no budget (the engine never aligned)', ha='center',
                transform=ax.transAxes)
    ax.set_xlabel('time since first output, min')
    ax.set_ylabel('horizontal error at alert probability, m')
    ax.set_title(f'{title}: radius by source group')
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)


# -- command line ------------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='navprop-replay', description=__doc__.split('\n\n')[0])
    parser.add_argument('bags', nargs='+', type=Path, metavar='BAG', help='bags to replay')
    parser.add_argument('--params', type=Path, help='ros__parameters YAML (as the node)')
    parser.add_argument('--remap', action='append', default=[], metavar='NAME:=TOPIC',
                        help='topic remapping, e.g. imu:=/imu/data (repeatable)')
    parser.add_argument('--out', type=Path, default=Path('out/replay'), help='output directory')
    parser.add_argument('--jobs', type=int, default=1, help='bags replayed in parallel')
    parser.add_argument('--live', action='store_true', help='publish the bag for a live node')
    parser.add_argument('--rate', type=float, default=1.0, help='--live: times real time')
    return parser


def _job(args: tuple) -> ReplayResult | ToolError:
    try:
        return replay_bag(*args[:4], params_name=args[4], progress=args[5])
    except ToolError as exc:
        return exc


def main(argv: list[str] | None = None) -> int:
    """Run the replay; return the exit status."""
    args = _parser().parse_args(argv)
    try:
        remaps = parse_remaps(args.remap)
        params = load_params(args.params)
        if args.jobs < 1:
            raise ToolError(f'--jobs {args.jobs}: must be at least 1')
        if args.live:
            if not args.rate > 0 or not math.isfinite(args.rate):
                raise ToolError(f'--rate {args.rate}: must be positive')
            from navprop_ros.tools.live import publish_bags
            return publish_bags(args.bags, remaps, params, rate=args.rate)
        dirs = output_dirs(args.out, args.bags)
    except ToolError as exc:
        print(f'navprop-replay: error: {exc}', file=sys.stderr)
        return exc.exit_status
    progress = sys.stderr.isatty()
    name = str(args.params) if args.params else 'defaults'
    jobs = [(bag, params, remaps, d, name, progress and args.jobs == 1)
            for bag, d in zip(args.bags, dirs)]
    status = 0
    try:
        if args.jobs > 1 and len(jobs) > 1:
            with ProcessPoolExecutor(max_workers=min(args.jobs, len(jobs))) as pool:
                results = list(pool.map(_job, jobs))
        else:
            results = [_job(job) for job in jobs]
    except KeyboardInterrupt:
        print('navprop-replay: interrupted', file=sys.stderr)
        return 130
    for result in results:
        if isinstance(result, ToolError):
            print(f'navprop-replay: error: {result}', file=sys.stderr)
            status = max(status, result.exit_status)
            continue
        print(result.line)
        if result.stopped:
            print(f'navprop-replay: error: {result.bag}: truncated or corrupt bag: '
                  f'{result.stopped}; outputs cover the prefix', file=sys.stderr)
            status = max(status, 2)
        if result.interrupted:
            status = max(status, 130)
    return status


def main_exit() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == '__main__':
    main_exit()
