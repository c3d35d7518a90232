# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Run a tool's ``main`` in this process and keep what it printed."""

import contextlib
import io

__all__ = ['run_main']


def run_main(main, argv):
    """Return ``(status, stdout, stderr)`` of ``main`` on ``argv`` (each made a string)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main([str(a) for a in argv])
    return status, out.getvalue(), err.getvalue()
