# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``python -m navprop_ros.node``: run the node."""

from navprop_ros.node.main import main_exit

main_exit()
