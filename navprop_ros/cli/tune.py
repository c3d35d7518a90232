# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``navprop-tune``: estimate the source coefficients from the drift between fixes.

The fit between fixes: :mod:`navprop_ros.evaluation.tune`; with ``--outages``,
the cross-validated fit to GNSS-outage drifts:
:mod:`navprop_ros.evaluation.outage_fit`.
"""

import argparse
import math
import sys
from pathlib import Path

from navprop_ros.bags.bagio import parse_remaps
from navprop_ros.bags.output_dirs import claim_output_file
from navprop_ros.cli.common import (add_node_identity, add_overwrite, add_remap, error_status,
                                    EXIT_STATUSES, input_paths, parse_tool_args, tool_parser)
from navprop_ros.errors import ParamsError, ToolError
from navprop_ros.evaluation.outage_fit import (check_outage_fit, implausible_outage_fit,
                                               nothing_tuned, report, run_tune,
                                               write_tuned_params)
from navprop_ros.evaluation.outages import load_run
from navprop_ros.evaluation.tune import (check_fix_fit, implausible_fix_fit, report_text,
                                         tune_from_fixes, write_params)
from navprop_ros.pipeline.build import load_params
from navprop_ros.replay.fleet import CLUSTER_HELP, cluster_from_args, JobFailure

__all__ = ['main', 'main_exit']

_NOTHING_TUNED_EXIT = '1 nothing tuned: no coefficient is observed (no file is written)'


def _refused(problems: list[str], args: argparse.Namespace) -> bool:
    """Print why a fit is clamped or implausible; return whether it is refused (no --force)."""
    if not problems:
        return False
    what = 'written anyway (--force)' if args.force else \
        ('not written' if args.out is not None else 'refused') + ' (--force writes it)'
    print('navprop-tune: the fit is clamped or implausible against the prior, ' + what + ':\n'
          + '\n'.join(f'  {p}' for p in problems), file=sys.stderr)
    return not args.force


def main_outages(args: argparse.Namespace) -> int:
    """Run ``navprop-tune --outages``; return the exit status."""
    try:
        if not (args.outages >= 1.0 and math.isfinite(args.outages) and args.every > 0):
            raise ToolError(f'--outages {args.outages:g} (>= 1 s) and --every {args.every:g} '
                            f'(> 0) are needed')
        if args.out is not None:
            claim_output_file(args.out, overwrite=args.overwrite, inputs=input_paths(args))
        remaps = parse_remaps(args.remap)
        params = load_params(args.params, node_name=args.node_name, namespace=args.namespace)
        if args.params is None:
            raise ParamsError('--outages needs --params: the prior coefficients and the '
                              'IMU set-up')
        imu, ref = load_run(args.bags, remaps, params, reference=None,
                            progress=sys.stderr.isatty())
        result = run_tune(imu, ref, params, outage_s=args.outages, every_s=args.every)
        checks = [(str(bag), *load_run([bag], remaps, params, reference=None))
                  for bag in args.check or ()]
        check = check_outage_fit(checks, result.params, outage_s=args.outages,
                                 every_s=args.every) if checks else ''
    except ToolError as exc:
        return error_status('navprop-tune', exc)
    text = report(result, params, params['alert.probability'])
    print(text)
    print(check, end='')
    if _refused(implausible_outage_fit(result), args):
        return 2
    if nothing_tuned(result, params):
        print('nothing tuned: every fitted variance scale leaves the coefficients at the '
              'prior' + (f'; {args.out} not written' if args.out is not None else ''))
        return 1
    if args.out is not None:
        try:
            write_tuned_params(args.out, result.params, result.scales,
                               f'navprop-tune --outages {args.outages:g}: fitted on '
                               f'{result.fit_run.starts.size} outages of {args.bags[0]}')
        except ToolError as exc:
            return error_status('navprop-tune', exc)
        print(f'wrote {args.out}')
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = tool_parser('navprop-tune', __doc__, examples=[
        'navprop-tune BAG --reference fix --out tuned.yaml',
        'navprop-tune test/data/rover_slice --params config/rover_datasheet.yaml \\',
        '    --remap imu:=/imu/data_raw --outages 10 --out tuned.yaml',
    ], exits=(EXIT_STATUSES[0], _NOTHING_TUNED_EXIT, EXIT_STATUSES[1]
              + '; a fit at its clamps or implausible against the prior (unless --force)'))
    parser.add_argument('bags', nargs='*', type=Path, metavar='BAG', help='recordings')
    parser.add_argument('--reference', default='fix',
                        help='reference fixes: an input role (fix) or a topic')
    parser.add_argument('--params', type=Path, help='ros__parameters YAML (prior and setup)')
    add_remap(parser)
    add_node_identity(parser)
    parser.add_argument('--out', type=Path, help='write the tuned parameters YAML here')
    add_overwrite(parser)
    parser.add_argument('--outages', type=float, metavar='S',
                        help='fit to S-second GNSS outages instead (navprop-outages), '
                             'cross-validated on half of them')
    parser.add_argument('--every', type=float, default=10.0, help='--outages: start spacing, s')
    parser.add_argument('--jobs', type=int, default=1,
                        help="the fit between fixes: bags' statistics in a process pool")
    parser.add_argument('--cluster', metavar='SPEC',
                        help=f"the fit between fixes: bags' statistics as tasks; {CLUSTER_HELP}")
    parser.add_argument('--check', type=Path, nargs='+', metavar='BAG',
                        help='held-out recordings the fit does not see: its check is printed')
    parser.add_argument('--force', action='store_true',
                        help='write a fit that hits its clamps or is implausible against the '
                             'prior (> 10x in sigma, misalignment > 1 deg) instead of exit 2')
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the tuning; return the exit status."""
    args = parse_tool_args(_parser(), argv)
    if args.outages is not None:
        if args.cluster is not None or args.jobs != 1:
            return error_status('navprop-tune', ToolError(
                '--outages fits one recording: --cluster and --jobs are for the fit between '
                'fixes'))
        return main_outages(args)
    try:
        cluster = cluster_from_args(args.cluster, args.jobs)
        if args.out is not None:
            claim_output_file(args.out, overwrite=args.overwrite, inputs=input_paths(args))
        remaps = parse_remaps(args.remap)
        params = load_params(args.params, node_name=args.node_name, namespace=args.namespace)
        result = tune_from_fixes(args.bags, params, remaps, args.reference, cluster=cluster,
                                 say=lambda line: print(f'navprop-tune: {line}',
                                                        file=sys.stderr, flush=True))
        check = check_fix_fit(args.check, params, remaps, args.reference, result) \
            if args.check else ''
    except (ToolError, JobFailure) as exc:
        return error_status('navprop-tune', exc)
    print(report_text(result))
    if check:
        print(check)
    if _refused(implausible_fix_fit(result), args):
        return 2
    if not result.observed.any():
        if args.out is not None:
            print(f'navprop-tune: nothing tuned; {args.out} not written (it would equal the '
                  f'prior)', file=sys.stderr)
        return 1
    if args.out is not None:
        try:
            write_params(args.out, params, result.tuned())
        except ToolError as exc:
            return error_status('navprop-tune', exc)
        print(f'wrote {args.out}')
    return 0


def main_exit() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == '__main__':
    main_exit()
