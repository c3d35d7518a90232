# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``alert.quantity: protection_level`` against a protection level recomputed by quadrature.

Independent truth: each snapshot's ``cov_pos`` is turned into its principal
sigmas (numpy's eigh) and the probability outside a circle of radius ``r``
is integrated in polar coordinates (the radial integral is closed, the angle
is left to scipy.integrate.quad, as in
``test/core/statistics/test_protection_level.py``); the protection level is
Brent's root of that tail at the integrity risk. The engine's alert must rise
at the first tick whose true protection level reaches ``alert.threshold_m``,
and its forecast must put the crossing where the linear interpolation of the
true protection level between the forecast's horizons does.

Mutant: the same threshold on the 95 % radius (``alert.quantity: radius``)
raises the alert about 13 min later, and its forecast misses the protection
level's crossing by more than ten times the width of the horizons that
bracket it.
"""

import math

import numpy as np
import pytest
from scipy import stats

from navprop_ros.core.engine.budget import BudgetEngine
from navprop_ros.core.errors import ConfigError
from navprop_ros.core.sensors.units import DEG, KNOT
from navprop_ros.pipeline.params import engine_config, validate

from gaussian_truth import level_of, principal_sigmas, tail

pytestmark = pytest.mark.colcon
RISK = 1e-7
THRESHOLD_M = 4000.0
#: the 1-D and the circular Gaussian quantile factors at RISK: PL / s1 lies between them
ONE_D = float(stats.norm.isf(RISK / 2.0))
CIRCULAR = math.sqrt(-2.0 * math.log(RISK))
#: the forecast's horizons, as documented: every 5 s to 10 min, then every 60 s
HORIZONS = tuple(range(5, 601, 5)) + tuple(range(660, 7201, 60))
#: default sources (near circular at the crossing, axis ratio 0.998), and a 0.5 deg azimuth
#: misalignment (cross-track error: axis ratio 0.87 at the crossing, 0.002 at the start)
CASES = {'near_circular': {},
         'elliptical': {'sources.misalignment_arcsec': [30.0, 30.0, 1800.0]}}


def _truly_above(cov, threshold_m=THRESHOLD_M):
    """Return whether the true protection level reaches ``threshold_m``.

    The 1-D and the circular quantile of the major sigma bracket it; the
    quadrature decides in between.
    """
    s1, s2 = principal_sigmas(cov)
    if CIRCULAR * s1 < threshold_m:
        return False
    if ONE_D * s1 >= threshold_m:
        return True
    return tail(s1, s2, threshold_m) >= RISK


def _engine(**params):
    values = {'model': 'report', 'alert.threshold_m': THRESHOLD_M, 'alert.warn_before_s': 0.0,
              'alert.quantity': 'protection_level', 'integrity.risk': RISK, **params}
    return BudgetEngine(engine_config(validate(values)))


def _drive(engine, start, end, rate_hz=1.0, imu=False):
    """Feed heading 50 deg at 80 kt (and a level IMU) over [start, end]; return the snapshots."""
    snaps = []
    for k in range(int(round((end - start) * rate_hz)) + 1):
        t = start + k / rate_hz
        snaps += engine.on_heading(t, 50.0 * DEG).snapshots
        snaps += engine.on_speed(t, 80.0 * KNOT).snapshots
        if imu:
            yaw = math.radians(90.0 - 50.0) / 2.0
            snaps += engine.on_imu(t, quaternion=(0.0, 0.0, math.sin(yaw), math.cos(yaw)),
                                   omega=(0.0, 0.0, 0.0), force=(0.1, -0.05, 9.80665)).snapshots
    return snaps


def _first_true_crossing(snaps, start=0):
    """Return the index of the first snapshot from ``start`` whose true PL reaches the threshold."""
    return next(k for k in range(start, len(snaps)) if _truly_above(snaps[k].cov_pos))


def _first_raised(snaps, start=0):
    return next(k for k in range(start, len(snaps)) if snaps[k].update_needed)


@pytest.fixture(scope='module', params=sorted(CASES))
def flown(request):
    """Return (case, protection-level snapshots, radius snapshots): 2000 s, a tick a second."""
    sources = CASES[request.param]
    level = _drive(_engine(**sources), 0.0, 2000.0)
    radius = _drive(_engine(**sources, **{'alert.quantity': 'radius'}), 0.0, 2000.0)
    return request.param, level, radius


def test_the_published_level_is_the_quadrature_level(flown):
    """At 12 ticks from 10 s to 2000 s: the snapshot's PL is the truth to 1e-7 of itself.

    Measured: within 1.11e-9 (near circular) and 1.17e-9 (elliptical).
    """
    _, snaps, _ = flown
    for k in np.linspace(10, len(snaps) - 1, 12).astype(int):
        assert snaps[k].protection_level_m == pytest.approx(level_of(snaps[k].cov_pos, RISK),
                                                            rel=1e-7), snaps[k].stamp_s


def test_the_alert_rises_at_the_tick_the_true_level_crosses(flown):
    """update_needed first at the first tick whose true PL >= 4 km; the radius alert later.

    Measured: the true PL crosses at 1033 s (3996.94 m at 1032 s, 4003.66 m at 1033 s)
    near circular and 979 s elliptical (3998.24 m, 4004.82 m); the radius alert at 1811 s
    and 1751 s.
    """
    _, snaps, radius_snaps = flown
    crossing = _first_true_crossing(snaps)
    assert 0 < crossing < len(snaps) - 1
    assert _first_raised(snaps) == crossing
    assert all(s.update_needed for s in snaps[crossing:])  # latched: no fix
    # the mutant: the 95 % radius reaches the same threshold far later
    late = _first_raised(radius_snaps)
    assert radius_snaps[late].stamp_s - snaps[crossing].stamp_s > 600.0


@pytest.mark.parametrize('early_s', [100.0, 300.0, 600.0])
def test_the_forecast_puts_the_crossing_between_the_horizons(flown, early_s):
    """time_to_update at an early tick: the linear interpolation of the true PL between horizons.

    The forecast holds the heading and the speed, as the run does, so the true PL
    at ``early + h`` is the snapshot's there. The forecast must equal the linear
    interpolation between the bracketing horizons, to the time the PL takes to
    grow by twice the forecast radius' relative error (1e-5; about 0.012 s: measured
    within 0.0017 s), and the tick where the PL actually crosses must lie in that
    bracket (5 s or 60 s wide).
    """
    _, snaps, radius_snaps = flown
    by_stamp = {s.stamp_s: s for s in snaps}
    early = by_stamp[early_s]
    assert not early.update_needed and math.isfinite(early.time_to_update_s)
    levels = [(0.0, level_of(early.cov_pos, RISK))]
    for h in HORIZONS:
        levels.append((float(h), level_of(by_stamp[early_s + h].cov_pos, RISK)))
        if levels[-1][1] >= THRESHOLD_M:
            break
    (h_lo, pl_lo), (h_hi, pl_hi) = levels[-2:]
    interpolated = h_lo + (h_hi - h_lo) * (THRESHOLD_M - pl_lo) / (pl_hi - pl_lo)
    slope = (pl_hi - pl_lo) / (h_hi - h_lo)
    assert early.time_to_update_s == pytest.approx(interpolated, abs=2e-5 * THRESHOLD_M / slope)
    actual = snaps[_first_true_crossing(snaps)].stamp_s - early_s
    assert h_lo < actual <= h_hi
    assert abs(early.time_to_update_s - actual) <= h_hi - h_lo
    # the mutant: a forecast of the 95 % radius misses the crossing by more than the bracket
    radius_forecast = next(s for s in radius_snaps if s.stamp_s == early_s).time_to_update_s
    assert radius_forecast - actual > 10.0 * (h_hi - h_lo)


def test_the_alert_clears_on_a_fix_and_rises_again_at_the_next_crossing():
    """Full model with reset fixes: a fix clears the alert; it rises again when the PL does.

    A fix whose own protection level stays above (1 - hysteresis) of the
    threshold keeps it raised; a tight fix clears it, and the alert comes back
    at the first tick whose true protection level reaches the threshold again.
    """
    engine = _engine(model='full', **{'fix.mode': 'reset'})
    snaps = _drive(engine, 0.0, 1200.0, rate_hz=2.0, imu=True)
    assert _first_raised(snaps) == _first_true_crossing(snaps)
    # a loose fix: 1-sigma 3990 / 5.68 m per axis, PL 3990 m > 0.95 * 4000: still raised
    loose = (3990.0 / CIRCULAR) ** 2
    engine.on_fix(1200.2, np.diag([loose, loose, loose]))
    held = _drive(engine, 1200.5, 1210.0, rate_hz=2.0, imu=True)
    assert level_of(held[0].cov_pos, RISK) > 0.95 * THRESHOLD_M
    assert all(s.update_needed for s in held)
    engine.on_fix(1210.2, np.eye(3))
    after = _drive(engine, 1210.5, 2800.0, rate_hz=2.0, imu=True)
    assert not after[0].update_needed and after[0].elapsed_s < 1.0
    again = _first_true_crossing(after)
    assert 0 < again < len(after) - 1
    assert _first_raised(after) == again


def test_risk_zero_turns_the_level_off_and_refuses_the_alert_on_it():
    """integrity.risk 0: NaN protection level, the same radius; no alert on it, named."""
    off = _drive(_engine(**{'integrity.risk': 0.0, 'alert.quantity': 'radius'}), 0.0, 300.0)
    on = _drive(_engine(**{'alert.quantity': 'radius'}), 0.0, 300.0)
    assert len(off) == len(on) > 290
    assert all(math.isnan(s.protection_level_m) for s in off)
    assert all(math.isfinite(s.protection_level_m) for s in on)
    assert [s.radius_m for s in off] == [s.radius_m for s in on]
    with pytest.raises(ConfigError, match=r'alert\.quantity'):
        validate({'alert.quantity': 'protection_level', 'integrity.risk': 0.0})
    validate({'alert.quantity': 'protection_level', 'integrity.risk': 1e-5})  # accepted
