# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The report's 80-kt run fed to a live node through ``/clock``: what ``navprop-live-demo`` runs.

:func:`run_demo` starts ``navprop-node`` with ``use_sim_time``
(:func:`start_node`), publishes ``/clock``, IMU, heading (50 deg) and speed
(80 kt) at a chosen speed-up (:class:`Feeder`), prints the radius, the
forecast and the alert timeline from the node's ``/diagnostics``
(:class:`DiagnosticsWatch`) and stops the node as Ctrl-C does
(:func:`stop_node`).
"""

import math
import os
import signal
import subprocess
import sys
import threading
import time
from typing import Any, Protocol, TYPE_CHECKING

if TYPE_CHECKING:  # rclpy is imported when the demo starts, not for --help
    from rclpy.publisher import Publisher

__all__ = ['DiagnosticsWatch', 'status_row', 'wait_for_node', 'start_node', 'stop_node',
           'Feeder', 'feed', 'wait_for_stamp', 'run_demo']


class _KeyValue(Protocol):
    """What is read of a ``diagnostic_msgs/msg/KeyValue``."""

    key: str
    value: str


class _Status(Protocol):
    """What is read of a ``diagnostic_msgs/msg/DiagnosticStatus``."""

    hardware_id: str
    message: str
    values: list[_KeyValue]


class _DiagnosticArray(Protocol):
    """What is read of a ``diagnostic_msgs/msg/DiagnosticArray``."""

    status: list[_Status]


class DiagnosticsWatch:
    """The node's latest budget status and the timeline of its alert, from /diagnostics."""

    def __init__(self) -> None:
        self.latest: dict[str, str] = {}
        self.timeline: list[str] = []

    def on_array(self, array: _DiagnosticArray) -> None:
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


def status_row(latest: dict[str, str]) -> str:
    """Return one printed line: time, radius, bound, forecast and status."""
    ttu = float(latest['time_to_update_s'])
    forecast = 'now' if ttu == 0 else ('> lookahead' if math.isinf(ttu)
                                       else f'{ttu / 60:.1f} min')
    return (f'{float(latest["budget_stamp_s"]) / 60:6.1f} min '
            f'{float(latest["radius_m"]):7.0f} m {float(latest["bound_m"]):7.0f} m '
            f'{forecast:>12}  {latest["message"]}')


def wait_for_node(node_proc: 'subprocess.Popen[str]', pub_imu: 'Publisher',
                  pub_clock: 'Publisher', timeout_s: float = 30.0) -> bool:
    """Wait until the node subscribes to IMU and /clock; False (and a message) if it died."""
    deadline = time.monotonic() + timeout_s
    while pub_imu.get_subscription_count() == 0 or pub_clock.get_subscription_count() == 0:
        if time.monotonic() > deadline or node_proc.poll() is not None:
            stderr = node_proc.stderr
            print('navprop-live-demo: error: the node did not start:\n'
                  + (stderr.read() if node_proc.poll() is not None and stderr is not None
                     else ''),
                  file=sys.stderr)
            return False
        time.sleep(0.1)
    return True


def start_node() -> 'subprocess.Popen[str]':
    """Start navprop-node with use_sim_time on this process's ROS domain."""
    env = dict(os.environ)
    env.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 50))
    os.environ['ROS_DOMAIN_ID'] = env['ROS_DOMAIN_ID']
    # the node's defaults are config/navprop.yaml's values
    cmd = [sys.executable, '-m', 'navprop_ros.node', '--ros-args', '-p', 'use_sim_time:=true',
           '-p', 'input_qos:=reliable']
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)


def stop_node(proc: 'subprocess.Popen[Any]', *, timeout_s: float = 10.0) -> None:
    """Stop a node process as Ctrl-C does; kill it if it has not exited after ``timeout_s``."""
    if proc.poll() is not None:
        return
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


class Feeder:
    """The demo's rclpy node: publishers of the inputs, the /diagnostics watch, a spin thread."""

    def __init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray  # type: ignore[import-untyped]
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock  # type: ignore[import-untyped]
        from sensor_msgs.msg import Imu  # type: ignore[import-untyped]
        from std_msgs.msg import Float64  # type: ignore[import-untyped]

        rclpy.init(args=['navprop-live-demo'])  # not sys.argv: the options are not ROS args
        self.node = rclpy.create_node('navprop_live_demo')
        qos = QoSProfile(depth=1000,  # type: ignore[no-untyped-call]
                         reliability=ReliabilityPolicy.RELIABLE)
        self.clock = self.node.create_publisher(Clock, '/clock', qos)
        self.imu = self.node.create_publisher(Imu, 'imu', qos)
        self.heading = self.node.create_publisher(Float64, 'heading', qos)
        self.speed = self.node.create_publisher(Float64, 'speed', qos)
        self.watch = DiagnosticsWatch()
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
        from rclpy.utilities import try_shutdown
        self.executor.shutdown()
        self.spinner.join(timeout=10.0)
        self.node.destroy_node()  # type: ignore[no-untyped-call]
        try_shutdown()


def feed(feeder: Feeder, *, minutes: float, speedup: float, rate_hz: float) -> None:
    """Publish the run at ``speedup`` times real time, printing a row every 5 min."""
    from builtin_interfaces.msg import Time  # type: ignore[import-untyped]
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
    steps = int(minutes * 60 * rate_hz)
    next_print = 0.0
    for i in range(steps + 1):
        t = i / rate_hz
        stamp = time_msg(t, Time)
        feeder.clock.publish(Clock(clock=stamp))
        imu.header.stamp = stamp
        feeder.imu.publish(imu)
        feeder.heading.publish(Float64(data=heading))
        feeder.speed.publish(Float64(data=speed))
        delay = start + t / speedup - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        if t >= next_print and feeder.watch.latest:
            print(status_row(feeder.watch.latest), flush=True)
            next_print += 300.0


def wait_for_stamp(watch: DiagnosticsWatch, stamp_s: float, timeout_s: float) -> None:
    """Wait until the node's diagnostics reach ``stamp_s`` (at most ``timeout_s``)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if watch.latest and float(watch.latest['budget_stamp_s']) >= stamp_s:
            return
        time.sleep(0.05)


def run_demo(*, minutes: float, speedup: float, rate_hz: float) -> int:
    """Run the live demo; return the exit status (1 when the node did not start).

    Parameters
    ----------
    minutes : float
        Simulated duration.
    speedup : float
        Times real time.
    rate_hz : float
        Input rate, Hz of simulated time.

    Returns
    -------
    int
        0, or 1 when the node did not start (stopped in either case).
    """
    node_proc = start_node()
    feeder = Feeder()
    try:
        if not wait_for_node(node_proc, feeder.imu, feeder.clock):
            return 1
        while feeder.node.count_publishers('/diagnostics') == 0 and node_proc.poll() is None:
            time.sleep(0.05)
        time.sleep(0.2)
        print(f'feeding {minutes:g} min at 80 kt, heading 50 deg, {speedup:g}x '
              'real time')
        print(f'{"time":>10} {"radius":>9} {"bound":>9} {"forecast":>12}  status')
        feed(feeder, minutes=minutes, speedup=speedup, rate_hz=rate_hz)
        wait_for_stamp(feeder.watch, math.floor(minutes * 60), timeout_s=5.0)
        print('alert timeline:')
        for line in feeder.watch.timeline:
            print('  ' + line)
        return 0
    finally:
        stop_node(node_proc)
        feeder.close()
