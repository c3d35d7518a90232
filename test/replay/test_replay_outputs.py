# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The replay's output writers: snapshots written to a real MCAP bag and CSV, read back."""

import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from navprop_ros.core.engine.results import Snapshot
from navprop_ros.bags.bagio import TYPESTORE
from navprop_ros.errors import OutputPathError
from navprop_ros.replay.outputs import BudgetSeries, OUTPUT_TOPICS, OutputBag


def _snap(k):
    cov = np.diag([4.0 + k, 9.0, 16.0])
    return Snapshot(stamp_s=1_700_000_000.5 + k, elapsed_s=float(k), cov_pos=cov,
                    cov_att=np.eye(3) * 1e-8, radius_m=100.0 * (k + 1), bound_m=250.0 * (k + 1),
                    time_to_update_s=math.inf if k == 0 else 0.0, update_needed=k > 0,
                    terms={'gyro_bias_x': 1.0 / 3.0, 'misalignment_z': 2.0},
                    heading_rad=0.0, speed_mps=41.0, protection_level_m=500.0 * (k + 1))


def test_output_bag_round_trip(tmp_path):
    """Six topics per snapshot, stamped and logged at its time, with its numbers."""
    out = OutputBag(tmp_path / 'outputs', 'map', threshold_m=400.0, quantity='bound')
    for k in range(3):
        out.write(_snap(k))
    out.close()
    got: dict[str, list] = {}
    with AnyReader([tmp_path / 'outputs'], default_typestore=TYPESTORE) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == OUTPUT_TOPICS
        for conn, t_ns, raw in reader.messages():
            got.setdefault(conn.topic, []).append((t_ns, reader.deserialize(raw, conn.msgtype)))
    stamps = [1_700_000_000_500_000_000 + k * 10 ** 9 for k in range(3)]
    assert [t for t, _ in got['/navprop/covariance']] == stamps
    cov = got['/navprop/covariance'][1][1]
    assert cov.header.frame_id == 'map' and cov.header.stamp.nanosec == 500_000_000
    assert cov.pose.covariance[0] == 5.0 and cov.pose.covariance[7] == 9.0
    assert [m.data for _, m in got['/navprop/horizontal_error']] == [100.0, 200.0, 300.0]
    assert [m.data for _, m in got['/navprop/update_needed']] == [False, True, True]
    # bound 250 m < 400 m: OK; forecast, bound 500 m and 750 m >= 400 m: ERROR
    assert [m.status[0].level for _, m in got['/diagnostics']] == [0, 2, 2]
    status = got['/diagnostics'][1][1].status[0]
    assert status.name == 'navprop: inertial error budget'
    assert {kv.key: kv.value for kv in status.values}['term.misalignment_z_m'] == '2.000'


def test_output_bag_refuses_a_foreign_directory(tmp_path):
    """An existing directory that is not an output bag is not replaced."""
    (tmp_path / 'outputs').mkdir()
    (tmp_path / 'outputs' / 'keep.txt').write_text('mine')
    with pytest.raises(OutputPathError,
                       match=r'not a rosbag2 directory \(holds keep.txt\); not removing it'):
        OutputBag(tmp_path / 'outputs', 'map', threshold_m=1.0, quantity='radius')
    assert (tmp_path / 'outputs' / 'keep.txt').read_text() == 'mine'


def test_budget_series_csv(tmp_path):
    """Header from the first snapshot's terms; 6 decimals for time, 9 significant digits."""
    series = BudgetSeries(intervals=('sources.gyro_bias_dph', 'sources.accel_bias_ug'))
    assert series.csv() == ''
    series.write(_snap(0))
    series.write(_snap(1))
    (tmp_path / 'budget.csv').write_text(series.csv())
    lines = (tmp_path / 'budget.csv').read_text().splitlines()
    assert lines == [
        'time_s,radius_m,bound_m,time_to_update_s,update_needed,protection_level_m,'
        'gyro_bias_x_sigma_m,misalignment_z_sigma_m,intervals',
        '1700000000.500000,100,250,inf,0,500,0.333333333,2,sources.gyro_bias_dph;'
        'sources.accel_bias_ug',
        '1700000001.500000,200,500,0,1,1000,0.333333333,2,sources.gyro_bias_dph;'
        'sources.accel_bias_ug']
    assert [r[1] for r in series.rows] == [100.0, 200.0]


def _series(alerts, ttu_s, *, step_s=60.0, t0=1_700_000_000.0, terms=None):
    """Return a series of one snapshot per minute: the radius grows, gyro 3x misalignment_z.

    ``terms``: the terms of every snapshot instead (m).
    """
    if terms is None:
        terms = {'gyro_bias_x': 3.0, 'misalignment_z': 1.0, 'accel_scale_factor_x': 1e-9}
    series = BudgetSeries()
    for k, (alert, ttu) in enumerate(zip(alerts, ttu_s)):
        series.write(Snapshot(stamp_s=t0 + 30.0 + k * step_s, elapsed_s=k * step_s,
                              cov_pos=np.eye(3), cov_att=np.eye(3) * 1e-8,
                              radius_m=100.0 * (k + 1), bound_m=100.0 * (k + 1),
                              time_to_update_s=ttu, update_needed=alert,
                              terms=dict(terms),
                              heading_rad=0.0, speed_mps=41.0))
    return series


def test_summary_alert_intervals_in_minutes_since_the_start():
    """Alerts as intervals from the bag's start: from 2.5 min for 2 min, from 6.5 to the end."""
    from navprop_ros.replay.outputs import alert_intervals, summary_text
    from navprop_ros.replay.replayer import ReplayResult
    alerts = [False, False, True, True, False, False, True, True]
    series = _series(alerts, [600.0] * 8)
    t0 = 1_700_000_000.0
    assert alert_intervals(series.rows) == [(t0 + 150.0, t0 + 270.0), (t0 + 390.0, None)]
    result = ReplayResult(bag='b', out_dir='o', read=8, processed=8, counters={},
                          snapshots=8)
    text = summary_text(result, 'b', 'defaults', _Inputs(), series, 0.1, start_s=t0)
    assert 'alert: update needed from 2.5 min for 2.0 min\n' in text
    assert 'alert: update needed from 6.5 min to the end (1.0 min)\n' in text
    assert 'time: outputs from 0.5 to 7.5 min since the bag\'s start' in text
    assert 'ticks' not in text


class _Inputs:
    topics = {'imu': '/imu'}
    by_topic = {'/imu': ['imu']}


def test_budget_plot_tells_the_story(tmp_path):
    """Radius and bound on one axis with the threshold; the forecast panel under it."""
    from matplotlib.colors import to_rgba
    from navprop_ros.replay.outputs import plot_budget, PlotSettings
    t0 = 1_700_000_000.0
    alerts = [False] * 5 + [True] * 3
    ttu = [math.inf, 9000.0, 3000.0, 1200.0, 700.0, 500.0, 60.0, 0.0]
    settings = PlotSettings(threshold_m=750.0, probability=0.95, lookahead_s=7200.0,
                            warn_before_s=600.0, quantity='bound', start_s=t0)
    fig = plot_budget(tmp_path / 'budget.png', _series(alerts, ttu), [t0 + 200.0], 'probe',
                      settings)
    assert (tmp_path / 'budget.png').stat().st_size > 10_000
    top, strip, low = fig.axes
    assert '95 % probability' in top.get_ylabel()
    assert low.get_xlabel() == "time since the bag's start, min"
    minutes = (30.0 + 60.0 * np.arange(8)) / 60.0
    lines = {line.get_label(): line for line in top.get_lines()}
    np.testing.assert_allclose(lines['elapsed bound'].get_xdata(), minutes)
    np.testing.assert_allclose(lines['elapsed bound'].get_ydata(), 100.0 * np.arange(1, 9))
    assert list(lines['alert.threshold_m 750 m'].get_ydata()) == [750.0, 750.0]
    assert top.get_ylim()[1] >= 800.0  # radius, bound and threshold share one axis
    assert len(fig.axes) == 3  # no twin axis: the radius, the fixes' strip, the forecast
    # one legend entry per visible group (accel_scale_factor at 1e-9 m is not visible),
    # outside the data (anchored right of the axes)
    labels = top.get_legend_handles_labels()[1]
    assert [x for x in labels if x.endswith(' radius')] == [
        'gyro_bias: share of the 95 % radius', 'misalignment: share of the 95 % radius']
    assert len(labels) == len(set(labels))
    assert top.get_legend().get_bbox_to_anchor().x0 > top.get_window_extent().x1
    # the fix in a colour of no group, the update-needed band behind the stack
    fix = next(c for c in top.collections if c.get_label() == 'fix')
    stack_colours = {tuple(c.get_facecolor()[0][:3]) for c in top.collections
                     if c.get_label().endswith(' radius')}
    assert tuple(to_rgba(fix.get_color()[0])[:3]) not in stack_colours
    band = next(p for p in top.patches if p.get_label() == 'update needed')
    assert band.get_zorder() < min(c.get_zorder() for c in top.collections)
    np.testing.assert_allclose(band.get_x(), 5.5)  # from the first alert row
    # the forecast in minutes, capped at the lookahead, with the warning lead
    forecast = {line.get_label(): line for line in low.get_lines()}
    np.testing.assert_allclose(forecast['time to update'].get_ydata(),
                               np.minimum(np.array(ttu) / 60.0, 120.0))
    assert list(forecast['warning lead 10 min'].get_ydata()) == [10.0, 10.0]


def test_budget_plot_of_the_survey_bag_says_what_it_draws(tmp_path, monkeypatch):
    """navprop-replay bags/survey: shares labelled, threshold off scale, fixes as ticks.

    The bands were labelled "radius: gyro_bias" (each is the group's share of the
    variance times the radius), the 5556-m threshold above the 120-m axis had no line
    and no legend entry, and the 104 fixes were 10-pt markers that merged into a bar on
    the radius axis; the term columns of budget.csv were ``<term>_m`` beside the 95 %
    ``radius_m``, with nothing saying they are 1-sigma.
    """
    import navprop_ros.replay.run as run
    from navprop_ros.cli.replay import main as replay_main
    figures = []

    def keep(*args, **kwargs):
        figures.append(plot_budget(*args, **kwargs))
        return figures[-1]

    plot_budget = run.plot_budget
    monkeypatch.setattr(run, 'plot_budget', keep)
    bag = Path(__file__).resolve().parents[2] / 'bags' / 'survey'
    assert replay_main([str(bag), '--out', str(tmp_path / 'o')]) == 0
    header = (tmp_path / 'o' / 'budget.csv').read_text().splitlines()[0].split(',')
    assert header[:5] == ['time_s', 'radius_m', 'bound_m', 'time_to_update_s', 'update_needed']
    assert 'gyro_bias_x_sigma_m' in header
    assert header[5] == 'protection_level_m' and header[-1] == 'intervals'
    assert all(name.endswith('_sigma_m') for name in header[6:-1])
    top, strip, low = figures[0].axes
    labels = top.get_legend_handles_labels()[1]
    assert 'misalignment: share of the 95 % radius' in labels
    assert not [x for x in labels if x.startswith('radius: ')]
    assert top.get_ylim()[1] < 5556.0
    assert 'alert.threshold_m 5556 m:\noff scale above (arrow)' in labels
    arrows = [a for a in top.texts if getattr(a, 'arrow_patch', None) is not None]
    assert len(arrows) == 1 and arrows[0].xy[1] == 1.0  # at the top edge
    ticks = next(c for c in strip.collections if c.get_label().startswith('fix'))
    assert len(ticks.get_segments()) == 104 and max(ticks.get_linewidths()) < 1.0
    assert not [c for c in top.collections if c.get_label() == 'fix']
    assert not [line for line in top.get_lines() if line.get_label() == 'fix']


def _stack_colours(fig):
    """Return the stack's colours by group name (RGB)."""
    return {c.get_label().removesuffix(': share of the 95 % radius'):
            tuple(c.get_facecolor()[0][:3])
            for c in fig.axes[0].collections if c.get_label().endswith(' radius')}


def _every_group_series(terms):
    return _series([False] * 4, [math.inf] * 4, terms=terms)


def test_budget_plot_gives_every_group_of_the_full_model_its_own_colour(tmp_path):
    """All 16 groups of the full model visible: 16 colours, none the fix's, threshold's or bound's.

    With 12 colours misalignment (13th by name) was drawn in accel_bias's blue.
    """
    from matplotlib.colors import to_rgb
    from navprop_ros.core.models.full_model import FULL_TERM_NAMES
    from navprop_ros.core.sensors.sources import group_of
    from navprop_ros.replay.outputs import plot_budget, PlotSettings
    settings = PlotSettings(threshold_m=750.0, probability=0.95, lookahead_s=7200.0,
                            warn_before_s=600.0, quantity='bound', start_s=1_700_000_000.0)
    terms = {name: 1.0 for name in FULL_TERM_NAMES}
    groups = {group_of(name) for name in FULL_TERM_NAMES}
    assert len(groups) == 16
    colours = _stack_colours(plot_budget(tmp_path / 'all.png', _every_group_series(terms), [],
                                         'all', settings))
    assert set(colours) == groups
    assert len(set(colours.values())) == len(groups)
    assert not {to_rgb(c) for c in ('red', 'tab:cyan', 'black')} & set(colours.values())
    # a group keeps its colour when another is not visible
    terms.update({name: 1e-12 for name in FULL_TERM_NAMES if group_of(name) == 'baro'})
    fewer = _stack_colours(plot_budget(tmp_path / 'fewer.png', _every_group_series(terms), [],
                                       'fewer', settings))
    assert 'baro' not in fewer
    assert all(fewer[g] == colours[g] for g in fewer)


def _rosbags_marker(snap, frame_id, xyz, stamp):
    """Return rosbags' ``~/error_ellipse`` Marker of a snapshot (alert.probability 0.95).

    The layout is rosbags'; the numbers are the node's (test/messages/test_ellipse.py
    holds them to numpy's eigh).
    """
    from navprop_ros.messages.ellipse import error_ellipse
    t = TYPESTORE.types
    ellipse = error_ellipse(snap.cov_pos, 0.95)
    yaw = ellipse.angle_rad
    empty = np.zeros(0, dtype=np.uint8)
    header = t['std_msgs/msg/Header']
    return t['visualization_msgs/msg/Marker'](
        header=header(stamp=stamp, frame_id=frame_id), ns='navprop_error_ellipse', id=0,
        type=3, action=0,
        pose=t['geometry_msgs/msg/Pose'](
            position=t['geometry_msgs/msg/Point'](x=xyz[0], y=xyz[1], z=xyz[2]),
            orientation=t['geometry_msgs/msg/Quaternion'](
                x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))),
        scale=t['geometry_msgs/msg/Vector3'](x=2 * ellipse.semi_major_m,
                                             y=2 * ellipse.semi_minor_m, z=0.05),
        color=t['std_msgs/msg/ColorRGBA'](r=1.0, g=0.45, b=0.0, a=0.35),
        lifetime=t['builtin_interfaces/msg/Duration'](sec=0, nanosec=0), frame_locked=False,
        points=[], colors=[], texture_resource='',
        texture=t['sensor_msgs/msg/CompressedImage'](
            header=header(stamp=t['builtin_interfaces/msg/Time'](sec=0, nanosec=0),
                          frame_id=''), format='', data=empty),
        uv_coordinates=[], text='', mesh_resource='',
        mesh_file=t['visualization_msgs/msg/MeshFile'](filename='', data=empty),
        mesh_use_embedded_materials=False)


def _rosbags_outputs(snap, frame_id, xyz, threshold_m, quantity):
    """Return the nine output messages of a snapshot serialised by rosbags, by topic."""
    from navprop_ros.messages.diagnostics import budget_status
    from navprop_ros.messages.msgconv import pose_covariance36, time_msg
    t = TYPESTORE.types
    stamp = time_msg(snap.stamp_s, t['builtin_interfaces/msg/Time'])
    pose = t['geometry_msgs/msg/Pose'](
        position=t['geometry_msgs/msg/Point'](x=xyz[0], y=xyz[1], z=xyz[2]),
        orientation=t['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0))
    report = budget_status(snap, threshold_m=threshold_m, quantity=quantity)
    kv = t['diagnostic_msgs/msg/KeyValue']
    msgs = {
        '/navprop/covariance': t['geometry_msgs/msg/PoseWithCovarianceStamped'](
            header=t['std_msgs/msg/Header'](stamp=stamp, frame_id=frame_id),
            pose=t['geometry_msgs/msg/PoseWithCovariance'](
                pose=pose, covariance=np.array(pose_covariance36(snap)))),
        '/navprop/budget': t['geometry_msgs/msg/Vector3Stamped'](
            header=t['std_msgs/msg/Header'](stamp=stamp, frame_id=frame_id),
            vector=t['geometry_msgs/msg/Vector3'](x=snap.radius_m, y=snap.bound_m,
                                                  z=snap.time_to_update_s)),
        '/navprop/error_ellipse': _rosbags_marker(snap, frame_id, xyz, stamp),
        '/navprop/horizontal_error': t['std_msgs/msg/Float64'](data=snap.radius_m),
        '/navprop/error_bound': t['std_msgs/msg/Float64'](data=snap.bound_m),
        '/navprop/time_to_update': t['std_msgs/msg/Float64'](data=snap.time_to_update_s),
        '/navprop/protection_level': t['std_msgs/msg/Float64'](data=snap.protection_level_m),
        '/navprop/update_needed': t['std_msgs/msg/Bool'](data=snap.update_needed),
        '/diagnostics': t['diagnostic_msgs/msg/DiagnosticArray'](
            header=t['std_msgs/msg/Header'](stamp=stamp, frame_id=''),
            status=[t['diagnostic_msgs/msg/DiagnosticStatus'](
                level=report.level, name=report.name, message=report.message,
                hardware_id=report.hardware_id,
                values=[kv(key=k, value=v) for k, v in report.values])]),
    }
    return {topic: bytes(TYPESTORE.serialize_cdr(msg, OUTPUT_TOPICS[topic]))
            for topic, msg in msgs.items()}


@pytest.mark.parametrize('frame_id', ['', 'm', 'map', 'odom', 'base_lnk', 'navprop_map'])
def test_output_bag_writes_the_bytes_of_rosbags_serialiser(tmp_path, frame_id):
    """Every output message, written as CDR directly, is byte for byte rosbags' own."""
    from types import SimpleNamespace

    from navprop_ros.pipeline.position import VehiclePosition
    position = VehiclePosition()
    out = OutputBag(tmp_path / 'outputs', frame_id, threshold_m=400.0, quantity='bound',
                    position=position)
    snaps = [_snap(k) for k in range(3)]
    where = []
    for k, snap in enumerate(snaps):
        if k:  # an odometry position, then another
            point = SimpleNamespace(x=12.5 * k, y=-3.25, z=0.1 * k)
            position.take('odom', SimpleNamespace(pose=SimpleNamespace(
                pose=SimpleNamespace(position=point))))
        where.append(position.xyz())
        out.write(snap)
    out.close()
    got: dict[str, list] = {}
    with AnyReader([tmp_path / 'outputs'], default_typestore=TYPESTORE) as reader:
        for conn, _, raw in reader.messages():
            got.setdefault(conn.topic, []).append(bytes(raw))
    for k, snap in enumerate(snaps):
        want = _rosbags_outputs(snap, frame_id, where[k], 400.0, 'bound')
        assert {topic: raws[k] for topic, raws in got.items()} == want
