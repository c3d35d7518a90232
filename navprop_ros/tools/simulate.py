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
- ``/ins/fix`` ``sensor_msgs/msg/NavSatFix``: the free-inertial navigation
  solution, true position plus the INS error.

The INS error comes from the report's model, not from a nonlinear strapdown
mechanisation (``navprop_ros.core.strapdown`` was a first, slow cut being
written alongside, with no settled API): a
:class:`~navprop_ros.core.report_model.ReportModel` is propagated along
the trajectory (heading and speed held as the messages give them, steps of
``model_step_s``: 0.1 s, the node's default grid) and its
sensitivities ``S(t)`` (east, north per unit coefficient) are multiplied by a
drawn coefficient vector ``c`` (each coefficient normal with the scenario's
value as 1-sigma, from ``seed``).

Design for a fair consistency statement: the INS is position-updated at
every fix, as the node's budget is: its error restarts from that fix's error
(the model's ``reset_position``), and with ``realisation: per_segment`` a new
independent ``c`` is drawn for each segment between fixes. The INS error at
the end of a segment, ``S c + e_prev``, minus the new fix's noise ``e``, then
has exactly the covariance the budget predicts plus the fix covariance, and
the epochs are independent draws (neighbours share one fix noise, small
against the drift), so containment at 95 % is a binomial fraction about
0.95. ``realisation: constant`` keeps one ``c`` for the whole bag: the case
:mod:`navprop_ros.tools.tune` recovers. ``realisation: nominal`` uses the
coefficients themselves (signed) as ``c``. Fixes and INS outputs are stamped
10 ms after the node's 1-s publish ticks, so the last budget before a fix is
the prediction for it.
"""

import sys
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from navprop_ros.core.units import DEG
from navprop_ros.tools.cli import tool_parser
from navprop_ros.tools.errors import OutputPathError, ToolError
from navprop_ros.tools.scenario import load_scenario, positive, Scenario
from navprop_ros.tools.sensor_errors import aiding_inputs, draw_ins_errors, \
    fix_altitude_noise, imu_samples, noisy_speed
from navprop_ros.tools.sim_bag import SimMessages, write_bag
from navprop_ros.tools.trajectory import build_trajectory, message_times

__all__ = ['main', 'main_exit', 'load_scenario', 'simulate', 'SimResult', 'Scenario']


@dataclass(frozen=True, kw_only=True)
class SimResult:
    """What the simulation drew (for tests and tuning).

    Attributes
    ----------
    segments : list of ndarray
        The coefficient vector (12,) of each segment, SI.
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
    # the draws, in this order: coefficients and fix noise, IMU noise, speed noise, fix height
    ins = draw_ins_errors(sc, traj, times, inputs, rng)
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
            from navprop_ros.tools.simulate_static import simulate_static, static_overrides
            result = simulate_static(static_overrides(sc, args.imu_rate, args.duration_scale),
                                     args.out)
    except ToolError as exc:
        print(f'navprop-simulate: error: {exc}', file=sys.stderr)
        return exc.exit_status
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
