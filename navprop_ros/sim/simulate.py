# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A realistic rosbag2 (MCAP) from a scenario file (``navprop-simulate``).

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

The bag's directory holds ``navprop.yaml`` too: the node's parameters of the
IMU simulated (:mod:`navprop_ros.sim.sim_params`), for ``navprop-replay BAG
--params BAG/navprop.yaml``. No error source has a hidden default: the
scenario's ``imu`` white noise is zero unless stated.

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

from dataclasses import asdict, replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from navprop_ros.core.sensors.units import DEG
from navprop_ros.errors import OutputPathError
from navprop_ros.sim.report_model_ins import draw_report_model_ins_errors
from navprop_ros.bags.output_dirs import remove_bag_dir
from navprop_ros.sim.scenario import (check_message_count, message_rate, positive,
                                      read_scenario_tree, Scenario, scenario_from_file_tree)
from navprop_ros.sim.sensor_errors import (aiding_inputs, draw_ins_errors, fix_altitude_noise,
                                           imu_samples, noisy_speed)
from navprop_ros.sim.sim_bag import SimMessages, SimResult, write_bag
from navprop_ros.sim.sim_params import write_sim_params
from navprop_ros.sim.simulate_static import (load_static, simulate_static, static_overrides,
                                             StaticScenario)
from navprop_ros.sim.trajectory import build_trajectory, message_times

__all__ = ['load_scenario', 'simulate', 'simulate_scenario', 'with_options', 'SimResult',
           'Scenario', 'StaticScenario']


def load_scenario(path: Path, overrides: Mapping[str, Any] | None = None
                  ) -> Scenario | StaticScenario:
    """Read and check a scenario file; ScenarioError names the file and the key.

    A file with a ``static:`` section is a static scenario
    (:func:`navprop_ros.sim.simulate_static.load_static`, a frozen
    :class:`~navprop_ros.sim.simulate_static.StaticScenario`).

    Parameters
    ----------
    path : Path
        Scenario YAML.
    overrides : mapping, optional
        Keys laid over the file's before the checks (mappings merged key by
        key, other values, lists included, replaced), e.g.
        ``{'seed': 4, 'fixes': {'outages': []}}``.
    """
    tree = read_scenario_tree(path, overrides)
    if 'static' in tree:
        return load_static(tree, path)
    return scenario_from_file_tree(tree, path)


def simulate(sc: Scenario, out: Path, *, overwrite: bool = False) -> SimResult:
    """Write the scenario's bag to ``out``, a new rosbag2 directory, with its parameters.

    Beside the bag, ``out/navprop.yaml`` (:mod:`navprop_ros.sim.sim_params`)
    gives the node's parameters of the IMU simulated: every error source,
    zeros stated.

    With ``overwrite`` an earlier bag there is removed first
    (:func:`~navprop_ros.bags.output_dirs.remove_bag_dir`), once the
    scenario's size is checked.

    Raises
    ------
    ScenarioError
        More than :data:`~navprop_ros.sim.scenario.MAX_MESSAGES` messages.
    OutputPathError
        ``out`` exists (and is not an earlier bag to overwrite).
    """
    out = Path(out)
    traj = build_trajectory(sc)
    check_message_count(asdict(sc.rates), traj.duration_s)
    _clear(out, overwrite)
    rng = np.random.default_rng(sc.seed)
    times = message_times(sc, traj.duration_s)
    inputs = aiding_inputs(traj, times)
    # the draws, in this order: fix noise, IMU noise, speed noise, fix height (the
    # navigators draw from a stream of their own)
    if sc.ins_truth == 'report_model':
        ins = draw_report_model_ins_errors(sc, traj, times, inputs, rng)
    else:
        ins = draw_ins_errors(sc, times, rng)
    imu = imu_samples(sc, traj, times.imu, ins.segments[0], rng)
    speed = noisy_speed(inputs.speed_mps, rng)
    fix_up = fix_altitude_noise(sc, times.fix.size, rng)
    msgs = SimMessages(times=times, imu=imu, heading_deg=np.round(inputs.heading_rad / DEG * 1e6)
                       / 1e6, speed_mps=speed, ins=ins, fix_up_m=fix_up)
    counts = write_bag(out, sc, traj, msgs)
    write_sim_params(sc, out)  # the IMU simulated, as parameters: BAG/navprop.yaml
    start_ns = int(round(sc.start.time_s * 1e9))
    return SimResult(segments=ins.segments,
                     fix_times=[(start_ns + int(ns)) * 1e-9 for ns in times.fix],
                     messages=counts)


def _clear(out: Path, overwrite: bool) -> None:
    """Make way for the bag ``out``: remove an earlier bag (``overwrite``) or an empty one."""
    if overwrite or (out.is_dir() and not out.is_symlink() and not any(out.iterdir())):
        remove_bag_dir(out)
    if out.exists() or out.is_symlink():
        raise OutputPathError(f'{out}: exists already; not overwriting (give --overwrite)')


def with_options(sc: Scenario, imu_rate: float | None, duration_scale: float | None) -> Scenario:
    """Return the scenario with the command line's IMU rate and duration scale."""
    if imu_rate:
        sc = replace(sc, rates=replace(sc.rates, imu_hz=message_rate(imu_rate, '--imu-rate')))
    if duration_scale:
        scale = positive(duration_scale, '--duration-scale')
        legs = tuple(replace(leg, duration_s=leg.duration_s * scale) for leg in sc.route.legs)
        sc = replace(sc, route=replace(sc.route, legs=legs))
    return sc


def simulate_scenario(sc: Scenario | StaticScenario, out: Path, *, imu_rate: float | None = None,
                      duration_scale: float | None = None, overwrite: bool = False) -> SimResult:
    """Write either kind of scenario's bag, with the command line's options.

    An earlier bag in ``out`` is removed (``overwrite``) only once the
    scenario and its size are checked.
    """
    if isinstance(sc, Scenario):
        return simulate(with_options(sc, imu_rate, duration_scale), out, overwrite=overwrite)
    if imu_rate:
        message_rate(imu_rate, '--imu-rate')
    static = static_overrides(sc, imu_rate, duration_scale)
    message_rate(static.static.imu_hz, 'static.imu_hz')
    check_message_count({'imu_hz': static.static.imu_hz}, static.static.duration_s)
    _clear(Path(out), overwrite)
    return simulate_static(static, out)
