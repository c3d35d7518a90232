# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Node throughput and CPU against a null rclpy subscriber, measured in one run.

Phases, each with a fresh subscriber process and one publisher in this process:

1. blast IMU as fast as the publisher can (heading and speed at 50 Hz of
   message time) into a null subscriber, then into the navprop node:
   messages per second received/processed, and their ratio;
2. IMU paced at 1 kHz into each: CPU time per wall second, drops.

Run: ``.venv/bin/python bench/node_throughput.py [--seconds 8] [--model full|report]
[--sources default|all] [--baseline-deserialize] [--intervals]``. ``--sources all`` (or
``--all-sources``) switches every stochastic and temperature source on (24
budget terms with the full model). The node publishes at ``publish_rate_hz: 1``.
``--baseline-deserialize`` runs the node with the old IMU path (rclpy
deserialises each message into a Python object, handled one by one) so the
gain of the serialised, batched path shows side by side. The last line is
machine-readable: ``cpu_ratio=R throughput_ratio=T drops=N model=M sources=K
p99_ms=L max_ms=X`` (``K``: budget terms with a non-zero source; ``L``, ``X``:
the node's publish latency over the ticks of the 1-kHz phase, from taking the
message that completes a tick to having published its budget outputs (the
``/diagnostics`` that follows is outside the figure), as its ``/diagnostics``
report it).

``--intervals`` also measures the interval budget's cost (issue 29) in the
same run: after the phases above, 1-kHz phases into the node with the point
parameters and with the same parameters given as intervals
(:data:`INTERVAL_UPPER_ENDS`: a random constant, a white noise, a
Gauss-Markov sigma and its correlation time), alternated twice (point,
interval, point, interval). The point parameters are the run's with the
noise and Gauss-Markov terms switched on at the intervals' lower ends
(:data:`INTERVAL_LOWER_ENDS`, where the run has them off), so both budgets
have the same terms. The last line then ends with
``interval_cost_ratio=C interval_tick_cpu_ratio=U interval_p99_ms=Q
point_p99_ms=P interval_sources=J`` (``C``: the node's CPU per wall second
with intervals over without, the two phases of each summed; ``U``: the
same for the node thread's CPU per publish tick, the median of each phase,
as its ``/diagnostics`` report it (``latency.cpu_p50_ms``), summed over the
two phases; ``Q``, ``P``: the worse publish-latency p99 of each pair; ``J``:
the budget terms of both, which must be equal). Target: ``C`` <= 2.

``--navigator`` measures the consistency monitor instead: 1-kHz phases into
the node, without and with the navigator, alternated twice, all with a fix
every second of message time, the ones with it also with a ``navigator``
(``sensor_msgs/msg/NavSatFix``, 10 Hz of message time, its type taken from
the graph). The last line is then
``navigator_cpu_ratio=R fixes=F innovations=I model=M`` (``R``: CPU with the
navigator over CPU without; target below 1.05).
"""

import argparse
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, NavSatFix
from std_msgs.msg import Float64

HERE = Path(__file__).resolve().parent
QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def _cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


#: every stochastic and temperature source on (``--sources all``), datasheet units; with
#: the baro-aided vertical channel (its baro error) and the defaults' 12, 24 budget terms
ALL_SOURCES = {
    'sources.gyro_scale_factor_ppm': 20.0, 'sources.angle_random_walk_deg_per_sqrt_h': 0.005,
    'sources.velocity_random_walk_mps_per_sqrt_h': 0.01,
    'sources.gyro_bias_instability_dph': 0.005, 'sources.accel_bias_instability_ug': 20.0,
    'sources.rate_random_walk_dph_per_sqrt_h': 0.001,
    'sources.accel_bias_random_walk_ug_per_sqrt_h': 5.0,
    'sources.accel_bias_temp_coeff_ug_per_degc': 10.0,
    'sources.gyro_bias_temp_coeff_dph_per_degc': 0.001,
}


def node_overrides(model: str, all_sources: bool) -> dict:
    """Return the node's parameters (besides the defaults) for a run."""
    out = {'input_qos': 'reliable', 'publish_rate_hz': 1.0, 'model': model}
    if all_sources:
        out.update({key: [value] * 3 for key, value in ALL_SOURCES.items()})
        # the baro-aided vertical channel: the baro error is a source (a Gauss-Markov term)
        out['vertical.mode'] = 'baro_aided'
    return out


#: ``--intervals``: noise and Gauss-Markov terms at their intervals' lower ends, set in both
#: budgets where the run has them off (datasheet units)
INTERVAL_LOWER_ENDS = {
    'sources.angle_random_walk_deg_per_sqrt_h': 0.005,
    'sources.gyro_bias_instability_dph': 0.005,
    'sources.gyro_bias_correlation_time_s': 1800.0,
}
#: ``--intervals``: the upper ends: a random constant, a white noise, a Gauss-Markov
#: sigma and its correlation time (each at least its lower end)
INTERVAL_UPPER_ENDS = {
    'sources.gyro_bias_dph_max': 0.02,
    'sources.angle_random_walk_deg_per_sqrt_h_max': 0.01,
    'sources.gyro_bias_instability_dph_max': 0.01,
    'sources.gyro_bias_correlation_time_s_max': 7200.0,
}


def interval_overrides(overrides: dict) -> tuple[dict, dict]:
    """Return the point and the interval parameters of ``--intervals`` for a run's ones."""
    point = dict(overrides)
    for key, value in INTERVAL_LOWER_ENDS.items():
        point.setdefault(key, [value] * 3)
    interval = dict(point)
    interval.update({key: [value] * 3 for key, value in INTERVAL_UPPER_ENDS.items()})
    return point, interval


def active_sources(overrides: dict) -> int:
    """Return the number of budget terms with a non-zero source under these parameters.

    Counted on the model itself: terms whose covariance is non-zero after a
    minute of turning cruise with the sensor 10 degC off its calibration
    temperature.
    """
    import numpy as np
    from navprop_ros.pipeline import params as params_mod
    from navprop_ros.core.models.model import Kinematics
    values = params_mod.validate(overrides)
    kin = Kinematics(heading_rad=0.9, speed_mps=41.0, mat_lb=np.eye(3),
                     omega_ib_b=np.array([0.01, -0.01, 0.02]),
                     temperature_c=values['temperature.calibration_c'] + 10.0)
    model = params_mod.engine_config(values).make_model(kin)
    model.propagate(60.0, kin)
    return int(np.count_nonzero(np.trace(model.term_covariances(), axis1=1, axis2=2) > 0))


#: ``--baseline-deserialize``: the node built with the old IMU path injected
_BASELINE_NODE = ('import functools, sys; from navprop_ros.node.main import main; '
                  'from navprop_ros.node.navprop_node import NavpropNode; '
                  'sys.exit(main(sys.argv, make_node=functools.partial(NavpropNode, '
                  'imu_batches=False)))')


def _start_subscriber(kind: str, env: dict, overrides: dict,
                      baseline: bool = False) -> subprocess.Popen:
    if kind == 'null':
        cmd = [sys.executable, str(HERE / 'null_subscriber.py'), 'reliable']
    else:
        profile = ['-m', 'cProfile', '-o', os.environ['NAVPROP_PROFILE']] \
            if os.environ.get('NAVPROP_PROFILE') else []
        params = []
        for key, value in overrides.items():
            text = '[' + ', '.join(map(str, value)) + ']' if isinstance(value, list) else value
            params += ['-p', f'{key}:={text}']
        entry = ['-c', _BASELINE_NODE] if baseline else ['-m', 'navprop_ros.node']
        cmd = [sys.executable, *profile, *entry, '--ros-args', *params,
               '--log-level', 'navprop:=error']
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            env=env)


def _navsatfix(stamp_ns: int, lat_deg: float) -> NavSatFix:
    msg = NavSatFix()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    msg.status.status = 0
    msg.latitude, msg.longitude = lat_deg, 7.0
    msg.position_covariance = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.position_covariance_type = NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
    return msg


def _phase(node, pubs, kind: str, seconds: float, rate_hz: float | None, env: dict,
           overrides: dict, baseline: bool = False, fix_pub=None, nav_pub=None) -> dict:
    """Run one phase; ``fix_pub``: a fix every 1000 IMU messages, ``nav_pub``: INS at 10 Hz."""
    proc = _start_subscriber(kind, env, overrides, baseline)
    imu_pub, heading_pub, speed_pub = pubs
    deadline = time.monotonic() + 20
    while imu_pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(1.0)  # let discovery settle and the process finish importing
    msg = Imu()
    msg.orientation.w = 1.0
    msg.linear_acceleration.z = 9.80665
    sent = 0
    cpu0 = _cpu_seconds(proc.pid)
    start = time.monotonic()
    next_t = start
    while time.monotonic() - start < seconds:
        stamp_ns = sent * 1_000_000  # 1 kHz of message time
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        imu_pub.publish(msg)
        if sent % 20 == 0:
            heading_pub.publish(Float64(data=50.0))
            speed_pub.publish(Float64(data=41.0))
        if nav_pub is not None and sent % 100 == 0:
            nav_pub.publish(_navsatfix(stamp_ns, 45.0 + 1e-6 * (sent // 100)))
        if fix_pub is not None and sent % 1000 == 500:
            fix_pub.publish(_navsatfix(stamp_ns, 45.0))
        sent += 1
        if rate_hz:
            next_t += 1.0 / rate_hz
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
    elapsed = time.monotonic() - start
    time.sleep(2.5)  # drain, and let a 1 Hz diagnostics report the final count
    cpu = _cpu_seconds(proc.pid) - cpu0
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=20)
    received = None
    if kind == 'null':
        received = int(out.split()[0])
    return {'sent': sent, 'elapsed': elapsed, 'cpu': cpu, 'received': received, 'proc': proc}


def _navigator_runs(node, pubs, args, env: dict, overrides: dict, counts: dict,
                    model: str) -> bool:
    """Run the ``--navigator`` phases (without, with a navigator); return True if on target."""
    fix_pub = node.create_publisher(NavSatFix, 'fix', QOS)
    nav_pub = node.create_publisher(NavSatFix, 'navigator', QOS)
    results: dict[str, dict] = {}
    # alternated twice (without, with, without, with): a load that drifts falls on both
    for label in ('without', 'with') * 2:
        counts.clear()
        r = _phase(node, pubs, 'node', args.seconds, 1000.0, env, overrides,
                   fix_pub=fix_pub, nav_pub=nav_pub if label == 'with' else None)
        r.update(received=counts.get('imu', 0), fixes=counts.get('fix', 0),
                 innovations=counts.get('innovations', 0))
        if label in results:
            r = {key: value + results[label][key] for key, value in r.items()
                 if key != 'proc'}
        results[label] = r
        print(f'1kHz node {label} navigator: sent {r["sent"]:7d} in {r["elapsed"]:.1f} s, '
              f'processed {r["received"]:7d}, fixes {r["fixes"]}, innovations '
              f'{r["innovations"]}, CPU {100 * r["cpu"] / r["elapsed"]:5.1f} % of a core',
              flush=True)
    without, with_ = results['without'], results['with']
    ratio = (with_['cpu'] / with_['elapsed']) / (without['cpu'] / without['elapsed'])
    print(f'node: model {model}; load average {" ".join(f"{x:.2f}" for x in os.getloadavg())}')
    print(f'CPU ratio with/without navigator at 1 kHz: {ratio:.3f} (target < 1.05)')
    met = ratio < 1.05
    print(f'navigator_cpu_ratio={ratio:.3f} fixes={with_["fixes"]} '
          f'innovations={with_["innovations"]} model={model} targets_met={int(met)}', flush=True)
    return met


def _interval_runs(node, pubs, args, env: dict, overrides: dict,
                   counts: dict) -> tuple[str, bool]:
    """Run the ``--intervals`` phases (point, interval, twice).

    Returns the last line's keys and whether the cost ratio is on target (<= 2).
    """
    point, interval = interval_overrides(overrides)
    terms = {label: active_sources(values)
             for label, values in (('point', point), ('interval', interval))}
    results: dict[str, dict] = {}
    # alternated twice (point, interval, point, interval): a load that drifts falls on both
    for label in ('point', 'interval') * 2:
        counts.clear()
        r = _phase(node, pubs, 'node', args.seconds, 1000.0, env,
                   point if label == 'point' else interval)
        r.update(received=counts.get('imu', 0), p99_ms=counts.get('latency.p99_ms', math.nan),
                 tick_cpu_ms=counts.get('latency.cpu_p50_ms', math.nan))
        print(f'1kHz node {label:8s}: sent {r["sent"]:7d} in {r["elapsed"]:.1f} s, processed '
              f'{r["received"]:7d}, CPU {100 * r["cpu"] / r["elapsed"]:5.1f} % of a core, '
              f'p99 {r["p99_ms"]:.2f} ms, tick CPU p50 {r["tick_cpu_ms"]:.2f} ms', flush=True)
        if label in results:
            done = results[label]
            r = {key: done[key] + r[key]
                 for key in ('sent', 'elapsed', 'cpu', 'received', 'tick_cpu_ms')} | {
                'p99_ms': max(done['p99_ms'], r['p99_ms'])}
        results[label] = r
    ratio = ((results['interval']['cpu'] / results['interval']['elapsed'])
             / (results['point']['cpu'] / results['point']['elapsed']))
    drops = sum(r['sent'] - r['received'] for r in results.values())
    print(f'intervals: {", ".join(f"{k}={v}" for k, v in INTERVAL_UPPER_ENDS.items())}; '
          f'budget terms point {terms["point"]}, interval {terms["interval"]}; drops {drops}')
    tick_ratio = results['interval']['tick_cpu_ms'] / results['point']['tick_cpu_ms']
    print(f'CPU ratio interval/point budget at 1 kHz: {ratio:.3f} (target <= 2: '
          f'{"met" if ratio <= 2.0 else "NOT met"}); the node thread\'s CPU per publish tick '
          f'(p50): {tick_ratio:.3f}')
    return (f' interval_cost_ratio={ratio:.3f} interval_tick_cpu_ratio={tick_ratio:.3f}'
            f' interval_p99_ms={results["interval"]["p99_ms"]:.3f}'
            f' point_p99_ms={results["point"]["p99_ms"]:.3f}'
            f' interval_sources={terms["interval"]}', ratio <= 2.0)


def main() -> int:
    """Run the benchmark and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=8.0)
    parser.add_argument('--model', choices=('report', 'full'), default=None,
                        help='error model (default: the parameters\' default)')
    parser.add_argument('--sources', choices=('default', 'all'), default='default',
                        help="'all': every stochastic and temperature source on")
    parser.add_argument('--all-sources', action='store_true', help='the same as --sources all')
    parser.add_argument('--baseline-deserialize', action='store_true',
                        help='the old IMU path: deserialised by rclpy, one by one')
    parser.add_argument('--intervals', action='store_true',
                        help='also the interval budget against the point budget at 1 kHz')
    parser.add_argument('--navigator', action='store_true',
                        help='the consistency monitor: 1 kHz with fixes, without and with '
                             'a navigator input')
    args = parser.parse_args()
    from navprop_ros.core.sensors.parameters import default_of
    model = args.model or default_of('model')
    overrides = node_overrides(model, args.all_sources or args.sources == 'all')
    sources = active_sources(overrides)
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(200 + os.getpid() % 30)
    os.environ['ROS_DOMAIN_ID'] = env['ROS_DOMAIN_ID']
    rclpy.init()
    node = rclpy.create_node('bench_publisher')
    pubs = (node.create_publisher(Imu, 'imu', QOS), node.create_publisher(Float64, 'heading', QOS),
            node.create_publisher(Float64, 'speed', QOS))
    from diagnostic_msgs.msg import DiagnosticArray
    counts = {}

    def on_diag(array):
        for status in array.status:
            for kv in status.values:
                if kv.key == 'count.imu.accepted':
                    counts['imu'] = int(kv.value)
                elif kv.key == 'count.fix.accepted':
                    counts['fix'] = int(kv.value)
                elif kv.key == 'count.consistency.accepted':
                    counts['innovations'] = int(kv.value)
                elif kv.key in ('latency.p50_ms', 'latency.p99_ms', 'latency.max_ms',
                                'latency.cpu_p50_ms'):
                    counts[kv.key] = float(kv.value)

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, QOS)
    from rclpy.executors import SingleThreadedExecutor
    import threading
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()

    if args.navigator:
        met = _navigator_runs(node, pubs, args, env, overrides, counts, model)
        executor.shutdown()
        spinner.join(timeout=5.0)
        node.destroy_node()
        rclpy.try_shutdown()
        return 0 if met else 1
    results = {}
    for label, rate in (('1kHz', 1000.0), ('blast', None)):
        for kind in ('null', 'node'):
            counts.clear()
            r = _phase(node, pubs, kind, args.seconds, rate, env, overrides,
                       args.baseline_deserialize)
            if kind == 'node':
                r['received'] = counts.get('imu', 0)
                r['p50_ms'] = counts.get('latency.p50_ms', math.nan)
                r['p99_ms'] = counts.get('latency.p99_ms', math.nan)
                r['max_ms'] = counts.get('latency.max_ms', math.nan)
            results[(label, kind)] = r
            print(f'{label:5s} {kind:4s}: sent {r["sent"]:7d} in {r["elapsed"]:.1f} s, '
                  f'processed {r["received"]:7d} ({r["received"] / r["elapsed"]:8.0f} msg/s), '
                  f'CPU {100 * r["cpu"] / r["elapsed"]:5.1f} % of a core', flush=True)
    extra, intervals_met = _interval_runs(node, pubs, args, env, overrides, counts) \
        if args.intervals else ('', True)
    null_b, node_b = results[('blast', 'null')], results[('blast', 'node')]
    null_k, node_k = results[('1kHz', 'null')], results[('1kHz', 'node')]
    ratio = (node_b['received'] / node_b['elapsed']) / (null_b['received'] / null_b['elapsed'])
    cpu_ratio = (node_k['cpu'] / node_k['elapsed']) / (null_k['cpu'] / null_k['elapsed'])
    drops = node_k['sent'] - node_k['received']
    path = 'deserialised one by one (baseline)' if args.baseline_deserialize \
        else 'serialised, batched'
    print(f'node: model {model}, {sources} sources, IMU {path}; load average '
          f'{" ".join(f"{x:.2f}" for x in os.getloadavg())}')
    print(f'throughput ratio node/null (blast): {ratio:.2f} (target >= 3)')
    print(f'CPU ratio node/null at 1 kHz: {cpu_ratio:.2f} (target <= 0.8)')
    print(f'drops at 1 kHz: {drops} of {node_k["sent"]} (target 0)')
    print(f'publish latency at 1 kHz: p50 {node_k["p50_ms"]:.2f} ms, p99 {node_k["p99_ms"]:.2f} '
          f'ms, max {node_k["max_ms"]:.2f} ms over {int(node_k["elapsed"])} ticks '
          f'(target p99 < 10 ms with every source)')
    missed = [name for name, met in (('throughput', ratio >= 3.0), ('cpu', cpu_ratio <= 0.8),
                                     ('drops', drops == 0), ('p99', node_k['p99_ms'] < 10.0),
                                     ('intervals', intervals_met)) if not met]
    print(f'targets: {"all met" if not missed else "NOT met: " + ", ".join(missed)}')
    print(f'cpu_ratio={cpu_ratio:.3f} throughput_ratio={ratio:.3f} drops={drops} model={model} '
          f'sources={sources} p99_ms={node_k["p99_ms"]:.3f} max_ms={node_k["max_ms"]:.3f}'
          f'{extra} targets_met={int(not missed)}', flush=True)
    # stop and join the spin thread before the context goes: a thread still in
    # rclpy's wait at interpreter exit aborts the process (std::terminate)
    executor.shutdown()
    spinner.join(timeout=5.0)
    node.destroy_node()
    rclpy.try_shutdown()
    return 1 if missed else 0


if __name__ == '__main__':
    sys.exit(main())
