# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Fixtures for node tests: a real rclpy context, the node spinning in a thread."""

import os
import threading
import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from navprop_ros.node.navprop_node import NavpropNode


class Harness:
    """The node under test and a helper node, spinning on one background executor."""

    def __init__(self, context, overrides, **node_options):
        self.context = context
        self.node = NavpropNode(context=context, parameter_overrides=overrides, **node_options)
        self.helper = rclpy.create_node('navprop_test_helper', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.helper)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def wait_for(self, predicate, timeout=10.0, what='condition'):
        """Poll ``predicate`` until true; fail with ``what`` after ``timeout``."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return
            time.sleep(0.005)
        raise AssertionError(f'timed out waiting for {what}')

    def close(self):
        """Stop spinning and destroy both nodes."""
        self.executor.shutdown()
        self.thread.join(timeout=5.0)
        self.node.destroy_node()
        self.helper.destroy_node()


@pytest.fixture
def ros_context():
    """Return a fresh rclpy context on a domain of this test process."""
    context = rclpy.Context()
    domain = 20 + os.getpid() % 80
    rclpy.init(context=context, domain_id=domain)
    yield context
    rclpy.try_shutdown(context=context)


@pytest.fixture
def make_harness(ros_context):
    """Return ``make(overrides: dict, **node_options) -> Harness``; closed at teardown.

    ``node_options`` go to :class:`NavpropNode` (``access``, ``imu_batches``).
    """
    made = []

    def make(values=None, **node_options):
        overrides = [Parameter(k, value=v) for k, v in (values or {}).items()]
        harness = Harness(ros_context, overrides, **node_options)
        made.append(harness)
        return harness

    yield make
    for harness in made:
        harness.close()
