# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The benchmarks' common baseline and runner (a module of bench/, not a benchmark).

- :func:`bare_read`: ``AnyReader`` + ``deserialize`` of every message of a bag,
  the bare rosbags loop the tools' times are divided by;
- :func:`child_json`: run one measurement in a fresh interpreter and return
  the JSON object it printed last.
"""

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

__all__ = ['bare_read', 'child_json']


def bare_read(bag: Path) -> int:
    """Read and deserialise every message of ``bag``; return how many there were."""
    from rosbags.highlevel import AnyReader

    from navprop_ros.bags.bagio import TYPESTORE
    count = 0
    with AnyReader([Path(bag)], default_typestore=TYPESTORE) as reader:
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            count += 1
    return count


def child_json(script: str, *args: str) -> dict[str, Any]:
    """Run ``script --child ARGS...`` in a fresh interpreter; return its last line as JSON."""
    proc = subprocess.run([sys.executable, script, '--child', *args],
                          capture_output=True, text=True, check=True)
    result: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result
