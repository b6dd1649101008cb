"""``uvms campaign``: fault campaigns (faults x seeds x methods) on Dask, resumable.

A campaign file (``config/campaigns/*.yaml``, schema in ``docs/robustness.md``) names a
base scenario and a list of fault classes; :func:`expand` turns it into cells, one run of
one method with one seed and one fault case each. :func:`run_campaign` executes the cells
on a Dask distributed cluster: a :class:`distributed.LocalCluster` of ``--jobs`` worker
processes on the loopback interface, or the running scheduler given by ``--scheduler``
(past one machine). Each worker runs its cells in a long-lived child process of its own
(:class:`CellProcess`, ``python -m uvms_bringup.campaign serve FD``): imports, numba's
cache and the plans are loaded once per worker, not once per cell, and a cell that
crashes (even in compiled code) or hangs takes only that process with it: it is reported
as ``crashed`` and the campaign goes on; a worker that dies fails its cell the same way.
Finished cells have a ``result.json`` and are not rerun; rerunning the command resumes
(crashed and missing cells only).

The summary (``summary.csv``, ``summary.json``, ``summary.md`` with a figure) is built
from the cells' results: end-effector error and recovery per fault class and method,
limit violations, commands to failed actuators, crashes and unreadable bags.

This module is the command line and the one import path of the campaign; the code lives
in its parts (``docs/architecture.md``): :mod:`uvms_bringup.campaign_spec` (the file, the
fault cases, the cells and their keys), :mod:`uvms_bringup.campaign_pool` (the cell
processes), :mod:`uvms_bringup.campaign_metrics` (a cell's numbers, from the report's
functions), :mod:`uvms_bringup.campaign_plans` (the plan store),
:mod:`uvms_bringup.campaign_driver` (Dask) and :mod:`uvms_bringup.campaign_summary`.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
import json
import os
from pathlib import Path
import sys
from typing import Any

from uvms_bringup.campaign_driver import _payload, CampaignResult, run_campaign
from uvms_bringup.campaign_metrics import (
    cell_metrics,
    CELL_TOPICS,
    failed_commands,
    reported_failures,
)
from uvms_bringup.campaign_plans import code_digest as _code_digest
from uvms_bringup.campaign_plans import PLANS_DIR, PlanStore
from uvms_bringup.campaign_pool import CellProcess, execute_cell, run_cell_here, serve
from uvms_bringup.campaign_spec import (
    CampaignError,
    CampaignSpec,
    Cell,
    CELL_CODE_PACKAGES,
    cell_dir,
    cell_key,
    common_plan,
    DEFAULT_CELL_TIMEOUT_S,
    direction_losing_sets,
    FAULT_CLASSES,
    FaultCase,
    finished,
    load_campaign,
    RESULT_FILE,
)
from uvms_bringup.campaign_spec import expand as _expand
from uvms_bringup.campaign_summary import (
    aggregate,
    SUMMARY_COLUMNS,
    summary_markdown,
    write_summary,
)
from uvms_bringup.scenario import ScenarioError


def expand(spec: CampaignSpec, run_end_s: float, period_s: float | None,
           mode: str = 'in_process', digest: Callable[..., str] | None = None
           ) -> list[Cell]:
    """:func:`uvms_bringup.campaign_spec.expand`, keyed with this module's ``_code_digest``.

    (The code hash is looked up here at call time, so that a caller, a test, can swap it.)
    """
    return _expand(spec, run_end_s, period_s, mode, digest or _code_digest)


# --- command line --------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``uvms campaign``."""
    p.add_argument('spec', help='campaign file (config/campaigns/*.yaml) or installed name')
    p.add_argument('--out', default=None, help='output folder (default: runs/campaign/<name>)')
    p.add_argument('--jobs', type=int, default=os.cpu_count() or 1,
                   help='cells in parallel on this machine (a Dask LocalCluster of this many '
                        'worker processes; default: the CPU count)')
    p.add_argument('--scheduler', default=None,
                   help='address of a running Dask scheduler (tcp://host:8786) to run the '
                        'cells on instead of a local cluster')
    p.add_argument('--graph', action='store_true',
                   help='run each cell as a ROS graph (own ROS_DOMAIN_ID) instead of the '
                        'in-process twin')
    p.add_argument('--limit', type=int, default=None, help='run at most N unfinished cells')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')


def resolve_campaign(value: str) -> Path:
    """Return the campaign file: a path, or the name of an installed one."""
    from uvms_bringup.run import resolve_installed

    return resolve_installed(value, 'campaigns', 'campaign', CampaignError)


def campaign_cli(args: argparse.Namespace) -> str | None:
    """``uvms campaign``: returns an error string or None."""
    if args.jobs < 1:
        return f'--jobs must be >= 1 (got {args.jobs})'
    try:
        spec = load_campaign(resolve_campaign(args.spec))
    except CampaignError as exc:
        return str(exc)
    out = Path(args.out) if args.out else Path('runs') / 'campaign' / spec.name
    show = not args.no_progress and sys.stderr.isatty()
    try:
        if show:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
            )

            with Progress(TextColumn('[bold]campaign'), BarColumn(), MofNCompleteColumn(),
                          TextColumn('{task.description}'), TimeElapsedColumn()) as bar:
                task = bar.add_task('', total=None)

                def update(done: int, total: int, res: dict[str, Any]) -> None:
                    bar.update(task, completed=done, total=total,
                               description=f"{res.get('cell_id', '')} {res.get('status', '')}")

                result = run_campaign(spec, out, jobs=args.jobs, scheduler=args.scheduler,
                                      mode='graph' if args.graph else 'in_process',
                                      limit=args.limit, progress=update)
        else:
            def log(done: int, total: int, res: dict[str, Any]) -> None:
                print(f"[{done}/{total}] {res.get('cell_id')}: {res.get('status')}",
                      flush=True)

            result = run_campaign(spec, out, jobs=args.jobs, scheduler=args.scheduler,
                                  mode='graph' if args.graph else 'in_process',
                                  limit=args.limit, progress=log)
    except (CampaignError, ScenarioError, ValueError, OSError) as exc:
        return str(exc)
    print(f'campaign {spec.name}: {len(result.results)} cells done ({result.ran} run now, '
          f'{result.skipped} already finished), {len(result.crashed)} crashed; summary '
          f'{out / "summary.md"}')
    return None


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m uvms_bringup.campaign cell FILE`` (one cell) or ``serve FD`` (a worker's)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if len(argv) == 2 and argv[0] == 'cell':
        run_cell_here(json.loads(Path(argv[1]).read_text()))
        return 0
    if len(argv) == 2 and argv[0] == 'serve' and argv[1].isdigit():
        return serve(int(argv[1]))
    print('usage: python -m uvms_bringup.campaign cell CELL.json | serve FD '
          '(use `uvms campaign` to run a campaign)', file=sys.stderr)
    return 2


__all__ = ['CELL_CODE_PACKAGES', 'CELL_TOPICS', 'DEFAULT_CELL_TIMEOUT_S', 'FAULT_CLASSES',
           'PLANS_DIR', 'RESULT_FILE', 'SUMMARY_COLUMNS', 'CampaignError', 'CampaignResult',
           'CampaignSpec', 'Cell', 'CellProcess', 'FaultCase', 'PlanStore', '_payload',
           'aggregate', 'campaign_cli', 'cell_dir', 'cell_key', 'cell_metrics', 'common_plan',
           'direction_losing_sets', 'execute_cell', 'expand', 'failed_commands', 'finished',
           'load_campaign', 'main', 'reported_failures', 'run_campaign', 'run_cell_here',
           'serve', 'summary_markdown', 'write_summary']

if __name__ == '__main__':
    sys.exit(main())
