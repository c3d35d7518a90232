# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The replay's output bag read back by an independent reader: mcap with mcap-ros2-support.

rosbags writes the output bag and the other replay tests read it with rosbags; here the
Foxglove ``mcap`` reader and its ROS 2 decoder (their own CDR and message-definition parser)
read the same file, so a writer bug that rosbags would read back symmetrically is caught.
"""

import csv
import subprocess
import sys
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
TOPICS = {
    '/navprop/covariance': 'geometry_msgs/msg/PoseWithCovarianceStamped',
    '/navprop/budget': 'geometry_msgs/msg/Vector3Stamped',
    '/navprop/horizontal_error': 'std_msgs/msg/Float64',
    '/navprop/error_bound': 'std_msgs/msg/Float64',
    '/navprop/time_to_update': 'std_msgs/msg/Float64',
    '/navprop/protection_level': 'std_msgs/msg/Float64',
    '/navprop/error_ellipse': 'visualization_msgs/msg/Marker',
    '/navprop/update_needed': 'std_msgs/msg/Bool',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}
#: Monte Carlo draws per checked covariance: the containment's own noise is
#: sqrt(0.95 * 0.05 / N) = 3.4e-4, and the check allows 5 of it
DRAWS = 400_000


@pytest.fixture(scope='module')
def replayed(tmp_path_factory):
    """Replay bags/fixes (fixes every 30 s, a 20-min outage); return the output directory."""
    out = tmp_path_factory.mktemp('mcap') / 'fixes'
    proc = subprocess.run([sys.executable, '-m', 'navprop_ros.cli.replay',
                           str(ROOT / 'bags' / 'fixes'), '--out', str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return out


def _decoded(path: Path):
    """Return ``{topic: [(log_time_ns, message), ...]}`` and the summary's counts."""
    messages: dict[str, list] = {topic: [] for topic in TOPICS}
    with path.open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        counts = {ch.topic: summary.statistics.channel_message_counts[cid]
                  for cid, ch in summary.channels.items()}
        schemas = {ch.topic: summary.schemas[ch.schema_id].name
                   for ch in summary.channels.values()}
        for _, channel, message, decoded in reader.iter_decoded_messages():
            messages[channel.topic].append((message.log_time, decoded))
    return messages, counts, schemas


def _csv_rows(path: Path) -> list[dict[str, str]]:
    with path.open() as stream:
        return list(csv.DictReader(stream))


def test_mcap_reads_every_output_topic_with_its_type(replayed):
    """Each output topic is there with its ROS 2 type, one message per budget.csv row."""
    messages, counts, schemas = _decoded(replayed / 'outputs' / 'outputs.mcap')
    rows = _csv_rows(replayed / 'budget.csv')
    assert schemas == TOPICS
    assert all(counts[topic] == len(rows) == len(messages[topic]) for topic in TOPICS)


def test_scalars_and_stamps_agree_with_budget_csv(replayed):
    """The Float64 and Bool outputs are budget.csv's columns, stamped at its times."""
    messages, _, _ = _decoded(replayed / 'outputs' / 'outputs.mcap')
    rows = _csv_rows(replayed / 'budget.csv')
    time_s = np.array([float(r['time_s']) for r in rows])
    columns = {'/navprop/horizontal_error': 'radius_m', '/navprop/error_bound': 'bound_m',
               '/navprop/time_to_update': 'time_to_update_s',
               '/navprop/protection_level': 'protection_level_m'}
    for topic, column in columns.items():
        log_s = np.array([t for t, _ in messages[topic]]) * 1e-9
        values = np.array([m.data for _, m in messages[topic]])
        expected = np.array([float(r[column]) for r in rows])
        np.testing.assert_allclose(log_s, time_s, rtol=0, atol=1e-6)
        # budget.csv prints 9 significant digits: half a unit of the 9th is <= 5e-9 relative
        np.testing.assert_allclose(values, expected, rtol=5.01e-9, atol=0, err_msg=topic)
    needed = [m.data for _, m in messages['/navprop/update_needed']]
    assert needed == [r['update_needed'] == '1' for r in rows]
    bound = np.array([m.data for _, m in messages['/navprop/error_bound']])
    radius = np.array([m.data for _, m in messages['/navprop/horizontal_error']])
    assert np.all(bound >= radius)
    level = np.array([m.data for _, m in messages['/navprop/protection_level']])
    assert np.all(level > radius)  # at 1 - 1e-7, beyond the 95 % radius


def test_covariance_holds_the_published_radius(replayed):
    """The horizontal block of ~/covariance contains 95 % of draws within ~/horizontal_error.

    Independent of the project's radius code: Gaussian draws from the decoded 2x2 block.
    """
    messages, _, _ = _decoded(replayed / 'outputs' / 'outputs.mcap')
    covs = messages['/navprop/covariance']
    radii = messages['/navprop/horizontal_error']
    rng = np.random.default_rng(20261223)
    picks = np.linspace(10, len(covs) - 1, 6).astype(int)
    for k in picks:
        (t_cov, cov_msg), (t_rad, radius_msg) = covs[k], radii[k]
        assert t_cov == t_rad
        stamp = cov_msg.header.stamp
        assert stamp.sec * 10**9 + stamp.nanosec == t_cov
        assert cov_msg.header.frame_id == 'map'
        cov = np.array(cov_msg.pose.covariance).reshape(6, 6)
        np.testing.assert_array_equal(cov, cov.T)
        draws = rng.multivariate_normal(np.zeros(2), cov[:2, :2], size=DRAWS)
        inside = np.mean(np.hypot(draws[:, 0], draws[:, 1]) <= radius_msg.data)
        noise = np.sqrt(0.95 * 0.05 / DRAWS)
        assert abs(inside - 0.95) < 5 * noise, (k, inside)


def test_diagnostics_carry_the_budget(replayed):
    """Each DiagnosticArray names the budget and carries its radius and update flag."""
    messages, _, _ = _decoded(replayed / 'outputs' / 'outputs.mcap')
    radii = [m.data for _, m in messages['/navprop/horizontal_error']]
    for (_, diag), radius in zip(messages['/diagnostics'][::500], radii[::500]):
        (status,) = diag.status
        assert status.name.startswith('navprop')
        assert status.level in (0, 1, 2, 3)
        values = {kv.key: kv.value for kv in status.values}
        assert float(values['radius_m']) == pytest.approx(radius, abs=5e-4)
        assert values['update_needed'] in ('true', 'false')
        assert values['intervals'] == 'none'  # bags/fixes: every source a point
        assert float(values['protection_level_m']) > radius
