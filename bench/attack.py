# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Attack the live node as a hostile or broken publisher would (issue 15).

Runs every attack of ``test/node/attacks.py`` against the real node over DDS,
each on a private ROS domain: future stamps and clock jumps, long gaps,
~/realign and ~/reset after the clock ran ahead, huge IMU values with
``model: full``, a non-finite covariance inside the engine, a reliable flood,
invalid fixes, parameter changes, overload, messages and ``frame_id``, and
SIGHUP. Prints one line per attack and ends with one machine-readable line::

    survived=N of M

Run: ``.venv/bin/python bench/attack.py [NAME ...]``; exit status 0 when all
survived, 1 otherwise.
"""

import os
import sys
import time
import traceback
from pathlib import Path

import rclpy
from rclpy.parameter import Parameter

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test' / 'node'))

from attacks import ATTACKS  # noqa: E402
from conftest import Harness  # noqa: E402


def _run(attack) -> str | None:
    """Run one attack on a fresh context; return None if survived, else why not."""
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=20 + os.getpid() % 80)
    made = []

    def make(values=None):
        overrides = [Parameter(k, value=v) for k, v in (values or {}).items()]
        harness = Harness(context, overrides)
        made.append(harness)
        return harness
    try:
        attack(make)
        return None
    except Exception as exc:  # any failure is a lost attack
        return f'{type(exc).__name__}: {exc}'.splitlines()[0][:200] or traceback.format_exc()
    finally:
        for harness in made:
            harness.close()
        rclpy.try_shutdown(context=context)


def main(argv: list[str]) -> int:
    """Run the attacks named (all by default); print the tally."""
    names = argv or sorted(ATTACKS)
    unknown = [n for n in names if n not in ATTACKS]
    if unknown:
        print(f'attack: unknown attack {unknown[0]!r}; one of {", ".join(sorted(ATTACKS))}',
              file=sys.stderr)
        return 2
    survived = 0
    for name in names:
        started = time.monotonic()
        why = _run(ATTACKS[name])
        took = time.monotonic() - started
        survived += why is None
        print(f'{name}: {"survived" if why is None else "FAILED " + why} ({took:.1f} s)',
              flush=True)
    print(f'survived={survived} of {len(names)}')
    return 0 if survived == len(names) else 1


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
