# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""navprop-allan on a 2-h, 100-Hz static bag (720 k samples) against a bare rosbags read.

The bag is ``config/scenarios/static_mems.yaml`` simulated once into
``/tmp/navprop_bench/static_mems`` (about 40 s). Each measurement runs in a
fresh subprocess:

- ``bare``: ``AnyReader`` + ``deserialize`` of every message of the bag;
- ``allan``: ``navprop-allan`` on it (read, Allan deviations, fit, every output).

Prints both times (wall and CPU) and their ratios with the load average, and
ends with one machine-readable line ``allan_s=... allan_cpu_s=... bare_read_s=...
bare_read_cpu_s=... ratio=... cpu_ratio=... load=... target_s=30 met=...
met_cpu=...`` (target: the tool under 30 s on 2 cores; on a shared, loaded
machine the CPU time is the figure to judge).
"""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

from bare_read import bare_read, child_json

ROOT = Path(__file__).resolve().parents[1]
BAG = Path('/tmp/navprop_bench/static_mems')
TARGET_S = 30.0


def _child(mode: str) -> None:
    t0, c0 = time.perf_counter(), time.process_time()
    if mode == 'bare':
        bare_read(BAG)
    else:
        import contextlib
        import io

        from navprop_ros.cli.allan import main
        with contextlib.redirect_stdout(io.StringIO()):
            status = main([str(BAG), '--out', '/tmp/navprop_bench/allan_out', '--overwrite'])
        assert status == 0
    print(json.dumps({'seconds': time.perf_counter() - t0, 'cpu': time.process_time() - c0}))


def _measure(mode: str) -> tuple[float, float]:
    got = child_json(__file__, mode)
    return float(got['seconds']), float(got['cpu'])


def main() -> int:
    """Run the benchmark; print the figures."""
    if len(sys.argv) == 3 and sys.argv[1] == '--child':
        _child(sys.argv[2])
        return 0
    if not BAG.exists():
        BAG.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run([sys.executable, '-m', 'navprop_ros.cli.simulate',
                        str(ROOT / 'config' / 'scenarios' / 'static_mems.yaml'), '--out',
                        str(BAG)], check=True)
    bare, bare_cpu = _measure('bare')
    allan, allan_cpu = _measure('allan')
    load = os.getloadavg()[0]
    print(f'{BAG}: bare rosbags read+deserialise {bare:.1f} s ({bare_cpu:.1f} s CPU); '
          f'navprop-allan {allan:.1f} s ({allan_cpu:.1f} s CPU): {allan / bare:.2f} x the bare '
          f'read ({allan_cpu / bare_cpu:.2f} x in CPU); load average {load:.1f}; '
          f'target < {TARGET_S:g} s')
    print(f'allan_s={allan:.2f} allan_cpu_s={allan_cpu:.2f} bare_read_s={bare:.2f} '
          f'bare_read_cpu_s={bare_cpu:.2f} ratio={allan / bare:.3f} '
          f'cpu_ratio={allan_cpu / bare_cpu:.3f} load={load:.1f} target_s={TARGET_S:g} '
          f'met={str(allan < TARGET_S).lower()} met_cpu={str(allan_cpu < TARGET_S).lower()}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
