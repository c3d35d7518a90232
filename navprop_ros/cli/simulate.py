# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``navprop-simulate``: write a realistic rosbag2 (MCAP) from a scenario file.

A scenario (YAML, safe loader; see ``config/scenarios/``) gives the start
point and time, a trajectory of level legs (heading, speed, duration) joined
by turns at a rate, the message rates, the error-source coefficients
(1-sigma, datasheet units as in the node's parameters), IMU noise, the
temperature, and optional GNSS fixes (a period or a list of times, noise, covariance,
outage windows).
The bag holds:

- ``/imu`` ``sensor_msgs/msg/Imu``: orientation (IMU = body FLU to ENU),
  angular rate (earth rate, transport rate and turn rate) and specific force
  (acceleration minus gravity, so +g on z when level) in the body frame, with
  the drawn accelerometer and gyro biases (sensor triad axes projected to the
  body), white noise and LSB quantisation;
- ``/heading`` ``std_msgs/msg/Float64`` (deg clockwise from north),
  ``/speed`` ``std_msgs/msg/Float64`` (m/s) and ``/temperature``
  ``sensor_msgs/msg/Temperature``;
- ``/fix`` ``sensor_msgs/msg/NavSatFix``: the reference, true position plus
  drawn noise with its diagonal covariance, none inside an outage;
- ``/ins/fix`` ``sensor_msgs/msg/NavSatFix``: the navigation solution of a
  strapdown navigator, true position plus its error.

The INS error comes from no error model: sampled navigators integrate the
nonlinear WGS-84 strapdown mechanisation along the scenario's motion with
sampled sensor errors (the coefficients as 1-sigma random constants, the
IMU's white noise as random walks) and do with each fix what ``fixes.mode``
says (``reset``: overwrite the position; ``filter``: a loosely coupled
error-state Kalman filter); see :mod:`navprop_ros.sim.strapdown_ins`. With
``realisation: per_segment`` each segment between fixes is published from
another independent navigator (each carried through every earlier fix), so
the epochs of a consistency check are independent draws; ``constant``
publishes one navigator; ``nominal`` uses the coefficients themselves.
The ``/imu`` messages carry the first navigator's constant biases; the
navigators integrate the motion's exact increments (at 1-s steps), not the
quantised 10-Hz messages. Fixes and INS outputs are stamped 10 ms after the
node's 1-s publish ticks, so the last budget before a fix is the prediction
for it.
"""

import sys
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.sensors.units import DEG
from navprop_ros.cli.common import error_status, tool_parser
from navprop_ros.errors import OutputPathError, ToolError
from navprop_ros.sim.scenario import load_scenario, positive, Scenario
from navprop_ros.sim.sensor_errors import (aiding_inputs, draw_ins_errors, fix_altitude_noise,
                                           imu_samples, noisy_speed)
from navprop_ros.sim.sim_bag import SimMessages, write_bag
from navprop_ros.sim.trajectory import build_trajectory, message_times

__all__ = ['main', 'main_exit', 'load_scenario', 'simulate', 'SimResult', 'Scenario']


@dataclass(frozen=True, kw_only=True)
class SimResult:
    """What the simulation drew (for tests and tuning).

    Attributes
    ----------
    segments : list of ndarray
        Each navigator's random constants (12,), SI.
    fix_times : list of float
        Stamps of the published fixes, s.
    messages : dict
        Messages per role.
    """

    segments: list[NDArray[np.float64]]
    fix_times: list[float]
    messages: dict[str, int]


def simulate(sc: Scenario, out: Path) -> SimResult:
    """Write the scenario's bag to ``out`` (a new rosbag2 directory)."""
    out = Path(out)
    if out.exists():
        raise OutputPathError(f'{out}: exists already; not overwriting')
    rng = np.random.default_rng(sc.seed)
    traj = build_trajectory(sc)
    times = message_times(sc, traj.duration_s)
    inputs = aiding_inputs(traj, times)
    # the draws, in this order: fix noise, IMU noise, speed noise, fix height (the
    # navigators draw from a stream of their own)
    if sc.ins_truth == 'report_model':
        from navprop_ros.sim.report_model_ins import draw_report_model_ins_errors
        ins = draw_report_model_ins_errors(sc, traj, times, inputs, rng)
    else:
        ins = draw_ins_errors(sc, times, rng)
    imu = imu_samples(sc, traj, times.imu, ins.segments[0], rng)
    speed = noisy_speed(inputs.speed_mps, rng)
    fix_up = fix_altitude_noise(sc, times.fix.size, rng)
    msgs = SimMessages(times=times, imu=imu, heading_deg=np.round(inputs.heading_rad / DEG * 1e6)
                       / 1e6, speed_mps=speed, ins=ins, fix_up_m=fix_up)
    counts = write_bag(out, sc, traj, msgs)
    start_ns = int(round(sc.start.time_s * 1e9))
    return SimResult(segments=ins.segments,
                     fix_times=[(start_ns + int(ns)) * 1e-9 for ns in times.fix],
                     messages=counts)


def _with_options(sc: Scenario, imu_rate: float | None, duration_scale: float | None) -> Scenario:
    """Return the scenario with the command line's IMU rate and duration scale."""
    if imu_rate:
        sc = replace(sc, rates=replace(sc.rates, imu_hz=positive(imu_rate, '--imu-rate')))
    if duration_scale:
        scale = positive(duration_scale, '--duration-scale')
        legs = tuple(replace(leg, duration_s=leg.duration_s * scale) for leg in sc.route.legs)
        sc = replace(sc, route=replace(sc.route, legs=legs))
    return sc


def main(argv: list[str] | None = None) -> int:
    """Run the simulator; return the exit status."""
    parser = tool_parser('navprop-simulate', __doc__, examples=[
        'navprop-simulate config/scenarios/report_run.yaml --out out/report_run',
        'navprop-simulate config/scenarios/survey.yaml --out out/survey --duration-scale 0.1',
    ])
    parser.add_argument('scenario', type=Path, help='scenario YAML')
    parser.add_argument('--out', type=Path, required=True, help='rosbag2 directory to create')
    parser.add_argument('--imu-rate', type=float, help='override rates.imu_hz')
    parser.add_argument('--duration-scale', type=float, help='scale every leg duration')
    args = parser.parse_args(argv)
    try:
        if '..' in args.out.parts:
            raise OutputPathError(f'--out {args.out}: a path with .. is refused')
        sc = load_scenario(args.scenario)
        if isinstance(sc, Scenario):
            result = simulate(_with_options(sc, args.imu_rate, args.duration_scale), args.out)
        else:
            from navprop_ros.sim.simulate_static import simulate_static, static_overrides
            result = simulate_static(static_overrides(sc, args.imu_rate, args.duration_scale),
                                     args.out)
    except ToolError as exc:
        return error_status('navprop-simulate', exc)
    total = sum(result.messages.values())
    print(f'{args.out}: {total} messages ('
          + ', '.join(f'{k} {v}' for k, v in sorted(result.messages.items()))
          + f'), {len(result.fix_times)} fixes, {len(result.segments)} error realisations')
    return 0


def main_exit() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == '__main__':
    main_exit()
