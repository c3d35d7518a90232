# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``navprop-outages``: the GNSS-outage test of a free-inertial navigator against the budget.

The method, the outputs under ``--out`` (``outages.csv``, ``summary.txt``,
``outages.png``) and the refusals: :mod:`navprop_ros.evaluation.outages`.
Several bags are several studies, one task each (one output directory per
bag under ``--out``), serially, with ``--jobs N`` in a process pool or with
``--cluster SPEC`` on Dask (:mod:`navprop_ros.replay.fleet`); the outputs
are the serial run's.
"""

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from navprop_ros.bags.bagio import parse_remaps
from navprop_ros.bags.output_dirs import output_dirs, write_output
from navprop_ros.cli.common import (add_node_identity, add_overwrite, add_remap, error_status,
                                    EXIT_STATUSES, input_paths, parse_tool_args, tool_parser)
from navprop_ros.errors import OutputPathError, ToolError
from navprop_ros.pipeline.build import load_params
from navprop_ros.evaluation.outages import (check_spacing, fixed_time_text, fixed_times,
                                            load_run, plot, run_study, START_MODES, summarise,
                                            summary_text, write_csv)
from navprop_ros.replay.fleet import CLUSTER_HELP, cluster_from_args, fleet_map, JobFailure

__all__ = ['main', 'main_exit']


def _parser() -> argparse.ArgumentParser:
    parser = tool_parser('navprop-outages', __doc__, examples=[
        'navprop-outages test/data/rover_slice --params config/rover_datasheet.yaml \\',
        '    --remap imu:=/imu/data_raw --outage 10 30 --out out/outages',
    ], exits=EXIT_STATUSES + ('130 interrupted by Ctrl-C',))
    parser.add_argument('bags', nargs='*', type=Path, metavar='BAG',
                        help='the recording (several: a study of each)')
    parser.add_argument('--params', type=Path, required=True, help='ros__parameters YAML')
    add_remap(parser)
    add_node_identity(parser)
    parser.add_argument('--reference', choices=('fix', 'odom'),
                        help='position reference (default: fix if present, else odom)')
    parser.add_argument('--outage', type=float, nargs='+', default=[10.0],
                        help='outage lengths, s (several at once: --outage 10 30 60)')
    parser.add_argument('--every', type=float,
                        help='outage start spacing, s (default: outage + --reconverge)')
    parser.add_argument('--start', choices=START_MODES, default='filter',
                        help="outage start: the INS/GNSS filter's state and covariance "
                             '(filter), or the reference, levelled (reference)')
    parser.add_argument('--reconverge', type=float, default=20.0,
                        help='time for the filter between outages (and before the first), s')
    parser.add_argument('--out', type=Path, default=Path('out/outages'), help='output directory')
    add_overwrite(parser)
    parser.add_argument('--jobs', type=int, default=1,
                        help='bags studied in parallel, in a process pool')
    parser.add_argument('--cluster', metavar='SPEC', help=CLUSTER_HELP)
    return parser


def _mkdir(out: Path) -> None:
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputPathError(f'--out {out}: cannot create the directory: {exc.strerror}') \
            from None


@dataclass(frozen=True)
class OutageJob:
    """One bag's study (picklable: a task of :func:`~navprop_ros.replay.fleet.fleet_map`)."""

    args: argparse.Namespace
    params: dict[str, Any]
    remaps: dict[str, str]
    bag: Path
    out: Path
    every_s: list[float]
    progress: bool = False


def study_bag(job: OutageJob) -> str:
    """Run one bag's outage study, write its outputs; return its summary."""
    args, params, out = job.args, job.params, job.out
    imu, ref = load_run([job.bag], job.remaps, params, reference=args.reference,
                        progress=job.progress)
    runs = run_study(imu, ref, params, lengths=args.outage, every_s=job.every_s,
                     start=args.start,
                     settle_s=args.reconverge if args.start == 'filter' else 0.0)
    p = params['alert.probability']
    summaries = [summarise(run, p) for run in runs]
    _mkdir(out)
    write_csv(out / 'outages.csv', runs, summaries)
    reference = f'{ref.topic} ({ref.kind}), start {args.start}'
    text = ''.join(summary_text(run, summary, source=str(job.bag), reference=reference)
                   for run, summary in zip(runs, summaries))
    text += fixed_time_text([row for run, summary in zip(runs, summaries)
                             for row in fixed_times(run, summary)], p)
    write_output(out / 'summary.txt', text)
    longest = int(np.argmax(args.outage))
    plot(out / 'outages.png', runs[longest], summaries[longest],
         f'{job.bag.name}: {runs[longest].starts.size} GNSS outages of '
         f'{args.outage[longest]:g} s from the {args.start}, params {args.params.name}')
    return text


def main(argv: list[str] | None = None) -> int:
    """Run the outage test; return the exit status."""
    args = parse_tool_args(_parser(), argv)
    try:
        every = check_spacing(args.outage, args.every, args.reconverge, args.start)
        remaps = parse_remaps(args.remap)
        params = load_params(args.params, node_name=args.node_name, namespace=args.namespace)
        outs = output_dirs(args.out, args.bags, overwrite=args.overwrite,
                           names=('outages.csv', 'summary.txt', 'outages.png'),
                           inputs=input_paths(args))
        cluster = cluster_from_args(args.cluster, args.jobs)
        serial = cluster.kind == 'serial'
        jobs = [OutageJob(args, params, remaps, bag, out, every,
                          serial and sys.stderr.isatty())
                for bag, out in zip(args.bags, outs)]
        outcomes = fleet_map(study_bag, jobs, cluster, labels=[str(b) for b in args.bags],
                             say=lambda line: print(f'navprop-outages: {line}',
                                                    file=sys.stderr, flush=True))
    except ToolError as exc:
        return error_status('navprop-outages', exc)
    except KeyboardInterrupt:
        print('navprop-outages: interrupted', file=sys.stderr)
        return 130
    status = 0
    for bag, outcome in zip(args.bags, outcomes):
        if isinstance(outcome, (ToolError, JobFailure)):
            named = str(outcome).startswith(str(bag)) or len(args.bags) == 1
            print(f'navprop-outages: error: {"" if named else f"{bag}: "}{outcome}',
                  file=sys.stderr)
            status = max(status, outcome.exit_status)
            if isinstance(outcome, JobFailure):
                print(outcome.details, end='', file=sys.stderr)
        else:
            print(outcome, end='')
    return status


def main_exit() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == '__main__':
    main_exit()
