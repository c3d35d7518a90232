# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A bag through the engine: the replayer, its outputs, runs of bags, the live node fed."""

__all__ = ['live', 'live_demo', 'outputs', 'replayer', 'run']
