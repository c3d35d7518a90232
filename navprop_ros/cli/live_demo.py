# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``navprop-live-demo``: the node fed the report's 80-kt run through ``/clock``.

Starts ``navprop-node`` with ``use_sim_time``, publishes ``/clock``, IMU,
heading (50 deg) and speed (80 kt) for 95 simulated minutes at ``--speedup``
times real time, and prints the radius, the forecast and the alert timeline
from the node's ``/diagnostics``.
"""

import math
import os
import signal
import subprocess
import sys
import threading
import time
from navprop_ros.cli.common import tool_parser

__all__ = ['main', 'stop_node']


class _DiagnosticsWatch:
    """The node's latest budget status and the timeline of its alert, from /diagnostics."""

    def __init__(self) -> None:
        self.latest: dict[str, str] = {}
        self.timeline: list[str] = []

    def on_array(self, array) -> None:
        """Take a DiagnosticArray: keep the node's budget status, note alert changes."""
        for status in array.status:
            values = {kv.key: kv.value for kv in status.values}
            if status.hardware_id != 'navprop' or 'budget_stamp_s' not in values:
                continue
            alert = values.get('update_needed')
            if alert != self.latest.get('update_needed'):
                self.timeline.append(f'{float(values["budget_stamp_s"]) / 60:6.1f} min  '
                                     f'update_needed -> {alert}: {status.message}')
            self.latest = dict(values, message=status.message)


def _row(latest: dict[str, str]) -> str:
    """Return one printed line: time, radius, bound, forecast and status."""
    ttu = float(latest['time_to_update_s'])
    forecast = 'now' if ttu == 0 else ('> lookahead' if math.isinf(ttu)
                                       else f'{ttu / 60:.1f} min')
    return (f'{float(latest["budget_stamp_s"]) / 60:6.1f} min '
            f'{float(latest["radius_m"]):7.0f} m {float(latest["bound_m"]):7.0f} m '
            f'{forecast:>12}  {latest["message"]}')


def _wait_for_node(node_proc, pub_imu, pub_clock, timeout_s: float = 30.0) -> bool:
    """Wait until the node subscribes to IMU and /clock; False (and a message) if it died."""
    deadline = time.monotonic() + timeout_s
    while pub_imu.get_subscription_count() == 0 or pub_clock.get_subscription_count() == 0:
        if time.monotonic() > deadline or node_proc.poll() is not None:
            print('navprop-live-demo: error: the node did not start:\n'
                  + (node_proc.stderr.read() if node_proc.poll() is not None else ''),
                  file=sys.stderr)
            return False
        time.sleep(0.1)
    return True


def _parser():
    parser = tool_parser('navprop-live-demo', __doc__, examples=[
        'navprop-live-demo', 'navprop-live-demo --minutes 20 --speedup 120'],
        exits=('0 success', '1 the node did not start', '2 bad usage'))
    parser.add_argument('--speedup', type=float, default=60.0, help='times real time')
    parser.add_argument('--minutes', type=float, default=95.0, help='simulated duration')
    parser.add_argument('--rate', type=float, default=2.0, help='input rate, Hz of sim time')
    return parser


def _start_node() -> subprocess.Popen:
    """Start navprop-node with use_sim_time on this process's ROS domain."""
    env = dict(os.environ)
    env.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 50))
    os.environ['ROS_DOMAIN_ID'] = env['ROS_DOMAIN_ID']
    # the node's defaults are config/navprop.yaml's values
    cmd = [sys.executable, '-m', 'navprop_ros.node', '--ros-args', '-p', 'use_sim_time:=true',
           '-p', 'input_qos:=reliable']
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)


def stop_node(proc: subprocess.Popen, *, timeout_s: float = 10.0) -> None:
    """Stop a node process as Ctrl-C does; kill it if it has not exited after ``timeout_s``."""
    if proc.poll() is not None:
        return
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


class _Feeder:
    """The demo's rclpy node: publishers of the inputs, the /diagnostics watch, a spin thread."""

    def __init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import Imu
        from std_msgs.msg import Float64

        rclpy.init(args=['navprop-live-demo'])  # not sys.argv: the options are not ROS args
        self.node = rclpy.create_node('navprop_live_demo')
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.clock = self.node.create_publisher(Clock, '/clock', qos)
        self.imu = self.node.create_publisher(Imu, 'imu', qos)
        self.heading = self.node.create_publisher(Float64, 'heading', qos)
        self.speed = self.node.create_publisher(Float64, 'speed', qos)
        self.watch = _DiagnosticsWatch()
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.watch.on_array, qos)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.spinner = threading.Thread(target=self.executor.spin, daemon=True)
        self.spinner.start()

    def close(self) -> None:
        """Stop the spin thread, then rclpy.

        A daemon thread still waiting inside rcl when the interpreter exits
        aborts the process (status 134), so it is joined first.
        """
        import rclpy
        self.executor.shutdown()
        self.spinner.join(timeout=10.0)
        self.node.destroy_node()
        rclpy.try_shutdown()


def _feed(feeder: _Feeder, args) -> None:
    """Publish the run at ``args.speedup`` times real time, printing a row every 5 min."""
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu
    from std_msgs.msg import Float64

    from navprop_ros.core.sensors.units import KNOT
    from navprop_ros.messages.msgconv import time_msg

    heading, speed = 50.0, 80 * KNOT
    yaw = math.radians(90.0 - heading)
    imu = Imu()
    imu.orientation.z, imu.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    imu.linear_acceleration.z = 9.80665
    start = time.monotonic()
    steps = int(args.minutes * 60 * args.rate)
    next_print = 0.0
    for i in range(steps + 1):
        t = i / args.rate
        stamp = time_msg(t, Time)
        feeder.clock.publish(Clock(clock=stamp))
        imu.header.stamp = stamp
        feeder.imu.publish(imu)
        feeder.heading.publish(Float64(data=heading))
        feeder.speed.publish(Float64(data=speed))
        delay = start + t / args.speedup - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        if t >= next_print and feeder.watch.latest:
            print(_row(feeder.watch.latest), flush=True)
            next_print += 300.0


def _wait_for_stamp(watch: _DiagnosticsWatch, stamp_s: float, timeout_s: float) -> None:
    """Wait until the node's diagnostics reach ``stamp_s`` (at most ``timeout_s``)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if watch.latest and float(watch.latest['budget_stamp_s']) >= stamp_s:
            return
        time.sleep(0.05)


def main(argv: list[str] | None = None) -> int:
    """Run the live demo; return the exit status."""
    args = _parser().parse_args(argv)
    node_proc = _start_node()
    feeder = _Feeder()
    try:
        if not _wait_for_node(node_proc, feeder.imu, feeder.clock):
            return 1
        while feeder.node.count_publishers('/diagnostics') == 0 and node_proc.poll() is None:
            time.sleep(0.05)
        time.sleep(0.2)
        print(f'feeding {args.minutes:g} min at 80 kt, heading 50 deg, {args.speedup:g}x '
              'real time')
        print(f'{"time":>10} {"radius":>9} {"bound":>9} {"forecast":>12}  status')
        _feed(feeder, args)
        _wait_for_stamp(feeder.watch, math.floor(args.minutes * 60), timeout_s=5.0)
        print('alert timeline:')
        for line in feeder.watch.timeline:
            print('  ' + line)
        return 0
    finally:
        stop_node(node_proc)
        feeder.close()


def main_exit() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == '__main__':
    main_exit()
