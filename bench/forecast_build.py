# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Cost of building the full model's forecast plan (``ForecastPlan.build``).

``python bench/forecast_build.py`` builds the plan of the node's default
look-ahead (``forecast_horizons``: 5 s to 10 min, then 60 s to 2 h, 230
horizons) with every stochastic and temperature source and the baro-aided
vertical channel (``bench/node_throughput.py --sources all``: 24 budget
terms) at a cruise with a new attitude each repetition, so that neither the
steps nor the plan come from the cache. Prints the CPU time per build (the
median and the best of ``--repeat``) and the load average: the machine may be
shared.
"""

import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from navprop_ros.pipeline import params as params_mod
from navprop_ros.core.engine.forecast import forecast_horizons
from navprop_ros.core.models.model import Kinematics
from navprop_ros.core.frames.rotations import mat_lb_from_heading

sys.path.insert(0, str(Path(__file__).resolve().parent))
from node_throughput import active_sources, node_overrides  # noqa: E402


def _kin(heading: float) -> Kinematics:
    mat = mat_lb_from_heading(heading)
    return Kinematics(heading_rad=heading, speed_mps=41.0, mat_lb=mat,
                      f_ib_b=mat.T @ np.array([0.0, 0.0, 9.80665]), temperature_c=30.0)


def main(argv=None) -> int:
    """Print the build cost."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeat', type=int, default=30, help='builds timed')
    parser.add_argument('--lookahead', type=float, default=7200.0, help='look-ahead, s')
    opts = parser.parse_args(argv)
    overrides = node_overrides('full', True)
    values = params_mod.validate(overrides)
    model = params_mod.engine_config(values).make_model(_kin(0.3))
    model.propagate(60.0, _kin(0.3))
    horizons = forecast_horizons(opts.lookahead)
    times = []
    for i in range(opts.repeat + 1):
        kin = _kin(0.3 + 0.01 * (i + 1))
        cpu = time.process_time()
        model.forecast_covariances(kin, horizons)
        if i:  # the first one warms up
            times.append(time.process_time() - cpu)
    print(f'ForecastPlan.build + one forecast: {active_sources(overrides)} sources, '
          f'{len(horizons)} horizons, {opts.repeat} builds: median '
          f'{statistics.median(times) * 1e3:.2f} ms, best {min(times) * 1e3:.2f} ms CPU; '
          f'load average {" ".join(f"{x:.2f}" for x in os.getloadavg())}')
    return 0 if all(math.isfinite(t) for t in times) else 1


if __name__ == '__main__':
    sys.exit(main())
