"""The ``uvms`` command line: ``info``, ``run``, ``report``, ``campaign``, ``bag repair|compare``.

Each verb is a thin argparse shell over :mod:`uvms_bringup.api`; a verb returns ``None``
on success or an error string, which ``main`` prints and turns into exit code 1.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from pathlib import Path
import sys

from uvms_bringup import api


def _info(_args: argparse.Namespace) -> str | None:
    infos = {pkg.name: pkg for pkg in api.info()}
    for pkg in infos.values():
        if pkg.prefix is None:
            print(f'{pkg.name}: NOT FOUND ({pkg.error})')
            continue
        print(f'{pkg.name}: {pkg.prefix}')
        for exe in pkg.executables:
            print(f'  executable  {exe}')
        for cfg in pkg.config_files:
            print(f'  config      {cfg}')
    model = api.model_config()
    print(f'model config: {model if model is not None else "not installed"}')
    not_found = [name for name, pkg in infos.items() if pkg.prefix is None]
    if not_found:
        return f'packages not found: {", ".join(not_found)}; source install/setup.bash'
    missing = [
        f'{pkg} {exe}'
        for pkg, exe in api.expected_executables()
        if exe not in {path.name for path in infos[pkg].executables}
    ]
    if missing:
        return f'executables not installed: {", ".join(missing)}'
    return None


def _run(args: argparse.Namespace) -> str | None:
    from uvms_bringup import run as run_api

    return run_api.run_cli(args)


def _report(args: argparse.Namespace) -> str | None:
    from uvms_bringup import report, summary

    def is_bag(value: str) -> bool:
        return (Path(value) / 'metadata.yaml').is_file() or any(Path(value).glob('*.mcap'))

    if args.markdown or not all(is_bag(b) for b in args.bags):
        # run directories or folders of runs: grouped by scenario (make demo)
        problem = report.check_definition_options(args)
        if problem:
            return problem
        if args.jobs is not None and args.jobs < 1:
            return f'--jobs must be >= 1, got {args.jobs}'
        rc = summary.summary_main(args.bags, args.json, args.plots, args.markdown,
                                  recovery_band_m=args.recovery_band,
                                  at_limit_band=args.at_limit_band, jobs=args.jobs)
    else:
        argv = [*args.bags, '--recovery-band', str(args.recovery_band),
                '--at-limit-band', str(args.at_limit_band)]
        if args.json:
            argv += ['--json', args.json]
        if args.plots:
            argv += ['--plots', args.plots]
        rc = report.report_main(argv)
    return None if rc == 0 else f'failed (exit {rc})'


def _campaign(args: argparse.Namespace) -> str | None:
    from uvms_bringup import campaign

    return campaign.campaign_cli(args)


def _add_campaign(p: argparse.ArgumentParser) -> None:
    from uvms_bringup import campaign

    campaign.add_arguments(p)


def _add_run(p: argparse.ArgumentParser) -> None:
    p.add_argument('scenario', help='scenario file, or the name of an installed one '
                   '(share/uvms_bringup/config/scenarios/<name>.yaml)')
    p.add_argument('--method', action='append', choices=['udmp_partial', 'udmp_total', 'cmp'],
                   help="planner method (repeatable); default: the scenario's methods")
    p.add_argument('--plan-cache', metavar='DIR',
                   help='keep the plans in DIR and take them from there (keyed by the planner '
                   "parameters, the model file and the installed code): runs with the same "
                   'planner parameters plan once, also across processes')
    p.add_argument('--fault-response', action='append', choices=['replan', 'none'],
                   help="run only the scenario's fault_response entries named (repeatable); "
                   'default: every entry')
    p.add_argument('--out', default='runs', help='output folder: <out>/<scenario>/<method>/ '
                   '(default: runs)')
    p.add_argument('--in-process', action='store_true',
                   help='step the cores in this process (no DDS), same bag layout')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    p.add_argument('--fail-on-missed-deadlines', action='store_true',
                   help='exit 1 when the simulator counted a missed deadline (real time: a '
                   'period run on a stale command; lockstep: no command within '
                   'lockstep.timeout_s); the run, its bag and run.json are kept')


def _add_report(p: argparse.ArgumentParser) -> None:
    p.add_argument('bags', nargs='+', help='bag directories, run directories, or a folder '
                   'of runs (every bag below it, grouped by scenario)')
    p.add_argument('--json', help='write the numbers to this JSON file')
    p.add_argument('--plots', help='write PNG figures into this folder')
    p.add_argument('--markdown', help='write the tables (and figure links) as Markdown')
    p.add_argument('--jobs', type=int, default=None, metavar='N',
                   help='processes for a folder of runs (default: one per CPU; 1: in this '
                   'process); the same numbers and figures whatever N')
    from uvms_bringup.report import add_definition_options

    add_definition_options(p)


def _bag(args: argparse.Namespace) -> str | None:
    from uvms_bringup import bag

    if args.action == 'compare':
        return _bag_compare(args)
    if len(args.dirs) != 1:
        return f'repair takes one bag directory, got {len(args.dirs)}'
    try:
        message = bag.repair_bag(args.dirs[0])
    except (OSError, ValueError) as exc:
        return f'{args.dirs[0]}: {exc}'
    print(message)
    return None


def _bag_compare(args: argparse.Namespace) -> str | None:
    from rosbags.highlevel import AnyReaderError

    from uvms_bringup import bag_compare

    if len(args.dirs) != 2:
        return f'compare takes two bag directories, got {len(args.dirs)}'
    ignore = [] if args.all_topics else [*bag_compare.IGNORED_BY_DEFAULT, *args.ignore]
    try:
        same, lines = bag_compare.compare_main(args.dirs[0], args.dirs[1], ignore)
    except (OSError, ValueError, AnyReaderError) as exc:
        return f'{" / ".join(args.dirs)}: cannot read: {exc}'
    print('\n'.join(lines))
    return None if same else 'the bags differ'


def _add_bag(p: argparse.ArgumentParser) -> None:
    p.add_argument('action', choices=['repair', 'compare'], help='repair DIR: write the '
                   'metadata.yaml (and MCAP summary) of a bag whose recorder was killed, in '
                   'place; compare A B: the same messages topic by topic (stamps and '
                   'canonical CDR)? exit 0 if so, 1 if not')
    p.add_argument('dirs', nargs='+', metavar='dir', help='bag directory (two for compare)')
    p.add_argument('--ignore', action='append', default=[], metavar='TOPIC',
                   help='compare: leave this topic out too (repeatable)')
    p.add_argument('--all-topics', action='store_true',
                   help='compare: every topic, /diagnostics and the markers included')


VERBS: dict[str, tuple[str, Callable[[argparse.Namespace], str | None]]] = {
    'info': ('print where each UVMS package, executable and config file is installed', _info),
    'run': ('run a scenario: planner, allocator, simulator and recorder as a ROS graph '
            '(or --in-process), one bag per method', _run),
    'report': ('analyse bags into the numbers and figures of the paper (Sec. 3)', _report),
    'campaign': ('run a fault campaign (faults x seeds x methods) locally or on a Dask '
                 'cluster; resumable; summary CSV/JSON/markdown', _campaign),
    'bag': ('bag tools: `uvms bag repair DIR` completes a bag whose recorder was killed; '
            '`uvms bag compare A B` says whether two bags hold the same messages', _bag),
}
ARGUMENTS: dict[str, Callable[[argparse.ArgumentParser], None]] = {
    'run': _add_run,
    'report': _add_report,
    'campaign': _add_campaign,
    'bag': _add_bag,
}


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``uvms``."""
    parser = argparse.ArgumentParser(
        prog='uvms', description='Underwater vehicle-manipulator system tools.'
    )
    parser.add_argument('--version', action='version', version=f'uvms {api.version()}')
    sub = parser.add_subparsers(dest='verb', metavar='VERB')
    for verb, (help_text, func) in VERBS.items():
        verb_parser = sub.add_parser(verb, help=help_text, description=help_text)
        verb_parser.set_defaults(func=func)
        if verb in ARGUMENTS:
            ARGUMENTS[verb](verb_parser)
    return parser


def interrupted_by_ctrl_c(exc: BaseException) -> bool:
    """Whether ``exc`` is Ctrl-C or was raised while handling it.

    A SIGINT that lands inside a compiled (numba) call comes back as a
    ``SystemError`` whose context is the ``KeyboardInterrupt``.
    """
    seen: set[int] = set()
    current: BaseException | None = exc
    while current is not None and id(current) not in seen:
        if isinstance(current, KeyboardInterrupt):
            return True
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return False


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``uvms``; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.verb is None:
        parser.print_help()
        return 0
    try:
        error = args.func(args)
    except (KeyboardInterrupt, Exception) as exc:  # Ctrl-C: one line, the shell's code
        if not interrupted_by_ctrl_c(exc):
            raise
        hint = ('; the finished cells are kept: run it again to resume'
                if args.verb == 'campaign' else '')
        print(f'uvms {args.verb}: interrupted{hint}', file=sys.stderr)
        return 130
    if error:
        print(f'uvms {args.verb}: {error}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
