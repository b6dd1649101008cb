"""The campaign's driver: every unfinished cell on a Dask cluster, then the summary.

:func:`run_campaign` plans the base scenario once, expands the cells, skips the finished
ones and submits the rest to a :class:`distributed.LocalCluster` (``--jobs`` workers on
the loopback) or a running scheduler, at most one cell per worker thread in flight.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import json
from pathlib import Path
from typing import Any

from uvms_bringup.analysis import json_safe
from uvms_bringup.campaign_plans import PLANS_DIR, plans_from
from uvms_bringup.campaign_pool import execute_cell
from uvms_bringup.campaign_spec import (
    CampaignSpec,
    Cell,
    cell_dir,
    common_plan,
    expand,
    finished,
    RESULT_FILE,
)
from uvms_bringup.campaign_summary import write_summary


def _payload(spec: CampaignSpec, out: Path, cell: Cell) -> dict[str, Any]:
    return {'cell_id': cell.cell_id, 'fault_class': cell.fault_class, 'case': cell.case,
            'method': cell.method, 'seed': cell.seed, 'scenario': cell.scenario,
            'scenario_name': spec.base_name, 'base_source': str(spec.source),
            'mode': cell.mode, 'run_dir': str(cell_dir(out, cell)),
            'plans_dir': str(out / PLANS_DIR),
            'recovery_band_m': spec.recovery_band_m, 'timeout_s': spec.cell_timeout_s,
            'cell_key': cell.key}


@dataclass
class CampaignResult:
    """What :func:`run_campaign` did."""

    out: Path
    results: list[dict[str, Any]]
    ran: int
    skipped: int

    @property
    def crashed(self) -> list[dict[str, Any]]:
        return [r for r in self.results if r.get('status') != 'ok']


def _client(jobs: int, scheduler: str | None) -> tuple[Any, Any]:
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler, timeout='30s'), None
    import dask

    # processes, one thread each (each runs its cells in its own CellProcess); the
    # loopback only. A worker that dies fails the cell it ran at once (no retry on
    # another worker: a cell that kills workers would kill them all).
    with dask.config.set({'distributed.scheduler.allowed-failures': 0}):
        cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                               host='127.0.0.1', dashboard_address=None, silence_logs=40)
    return Client(cluster), cluster


def run_campaign(spec: CampaignSpec, out: Path, *, jobs: int = 1, scheduler: str | None = None,
                 mode: str = 'in_process', limit: int | None = None,
                 progress: Callable[[int, int, dict[str, Any]], None] | None = None,
                 execute: Callable[[dict[str, Any]], dict[str, Any]] = execute_cell
                 ) -> CampaignResult:
    """Run every unfinished cell of ``spec`` on Dask; write the summary; return the results.

    Parameters
    ----------
    spec : the campaign.
    out : output folder (cells under ``out/cells/``, summary files in ``out``). With a
        remote ``scheduler`` it must be a folder every worker can write (shared storage).
    jobs : worker processes of the local cluster (ignored with ``scheduler``).
    scheduler : address of a running Dask scheduler (``tcp://host:8786``).
    mode : ``in_process`` (the twin) or ``graph`` (the ROS graph, one domain per run).
    limit : run at most this many (unfinished) cells (a smoke run of a large campaign).
    progress : called with ``(done, total, result)`` after each cell.
    execute : what a worker runs for one cell's payload (:func:`execute_cell`).

    Plans go through the :class:`PlanStore` in ``out/plans``: the base scenario's period
    search is done once per campaign folder (a resumed campaign does not repeat it) and
    each cell's plan once per fault case and method. Cells are submitted seed by seed,
    so the workers plan different cases at a time and the later seeds find their plans.
    """
    out.mkdir(parents=True, exist_ok=True)
    with plans_from(out / PLANS_DIR):
        period, end = common_plan(spec) if spec.common_period else (None, _base_end(spec))
    cells = expand(spec, end, period, mode)
    (out / 'campaign.json').write_text(json.dumps({
        'campaign': spec.name, 'source': str(spec.source), 'scenario': spec.base_name,
        'period_s': period, 'run_end_s': end, 'cells': len(cells), 'mode': mode},
        indent=1))
    results, todo = _unfinished(spec, out, cells, limit)
    skipped = len(results)
    ran = 0
    if todo:
        def record(cell: Cell, res: dict[str, Any]) -> None:
            nonlocal ran
            path = cell_dir(out, cell) / RESULT_FILE
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(json_safe(res), indent=1))
            results[cell.cell_id] = res
            ran += 1
            if progress is not None:
                progress(skipped + ran, skipped + len(todo), res)

        _run_on_dask(todo, lambda c: _payload(spec, out, c), execute, jobs, scheduler,
                     record)
    ordered = [results[c.cell_id] for c in cells if c.cell_id in results]
    write_summary(out, spec, ordered, len(cells))
    return CampaignResult(out, ordered, ran, skipped)


def _unfinished(spec: CampaignSpec, out: Path, cells: list[Cell], limit: int | None
                ) -> tuple[dict[str, dict[str, Any]], list[Cell]]:
    """Return the finished cells' results and the cells to run (seed by seed, ``limit``)."""
    results: dict[str, dict[str, Any]] = {}
    todo = []
    for cell in cells:
        done = finished(out, cell)
        if done is not None:
            results[cell.cell_id] = done
        else:
            todo.append(cell)
    if limit is not None:
        todo = todo[:max(0, limit)]
    seed_rank = {seed: i for i, seed in enumerate(spec.seeds)}
    todo.sort(key=lambda c: seed_rank.get(c.seed, 0))  # stable: case order within a seed
    return results, todo


def _run_on_dask(todo: list[Cell], payload: Callable[[Cell], dict[str, Any]],
                 execute: Callable[[dict[str, Any]], dict[str, Any]], jobs: int,
                 scheduler: str | None, record: Callable[[Cell, dict[str, Any]], None]
                 ) -> None:
    """Run ``execute(payload(cell))`` for each cell on Dask; ``record`` each result.

    At most one cell per worker thread is in flight: a worker that dies then takes only
    the cell it ran with it (Dask blames every task it held); its cell is recorded as
    ``crashed``.
    """
    from distributed import as_completed

    client, cluster = _client(jobs, scheduler)
    try:
        queue = iter(todo)
        futures: dict[Any, Cell] = {}
        flow = as_completed()

        def top_up() -> None:
            slots = max(1, sum(client.nthreads().values()))
            while len(futures) < slots:
                c = next(queue, None)
                if c is None:
                    return
                fut = client.submit(execute, payload(c), key=f'cell-{c.cell_id}',
                                    pure=False)
                futures[fut] = c
                flow.add(fut)

        top_up()
        for fut in flow:
            cell = futures.pop(fut)
            try:
                res = fut.result()
            except Exception as exc:  # noqa: BLE001 - a worker that died fails its cell
                res = {'status': 'crashed', 'reason': f'worker: {type(exc).__name__}: {exc}',
                       'cell_id': cell.cell_id, 'fault_class': cell.fault_class,
                       'case': cell.case, 'method': cell.method, 'seed': cell.seed}
            record(cell, res)
            top_up()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _base_end(spec: CampaignSpec) -> float:
    return common_plan(spec)[1]
