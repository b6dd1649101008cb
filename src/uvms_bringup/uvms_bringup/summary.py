"""``uvms report DIR --markdown FILE``: several scenarios' runs into one report.

A directory argument stands for every bag below it (``<dir>/<scenario>/<method>/bag``).
Runs are grouped by their bag's ``scenario`` metadata; each scenario gets a side-by-side
table (methods as columns) and its own figures. ``--json`` then writes
``{scenario: {method: metrics}}``.
"""

from __future__ import annotations

from collections.abc import Sequence
import json
import os
from pathlib import Path
import sys
from typing import Any


def expand_bags(paths: Sequence[str]) -> list[Path]:
    """Return the bag directories: each argument itself, or every bag found below it."""
    bags: list[Path] = []
    for value in paths:
        p = Path(value)
        if (p / 'metadata.yaml').is_file() or list(p.glob('*.mcap')):
            bags.append(p)
        elif (p / 'bag').is_dir():
            bags.append(p / 'bag')
        elif p.is_dir():
            found = sorted({m.parent for m in p.rglob('*.mcap')})
            bags.extend(found)
        else:
            bags.append(p)
    return bags


def _markdown_table(results: Sequence[dict[str, Any]], labels: Sequence[str]) -> str:
    from uvms_bringup.report import table_rows

    head = '| | ' + ' | '.join(labels) + ' |'
    sep = '|---|' + '---|' * len(labels)
    lines = [head, sep]
    for title, cells in table_rows(results):
        lines.append(f'| {title} | ' + ' | '.join(c.replace('|', '/') for c in cells) + ' |')
    return '\n'.join(lines)


def _notes(results: Sequence[dict[str, Any]], labels: Sequence[str]) -> list[str]:
    """Markdown bullets: what each run's numbers rest on (reference, demand, fault-free twin).

    Notes every run shares are written once (``all runs``).
    """
    per_run = []
    for r in results:
        items = [f'reference: {r.get("reference_note") or "none"}']
        if r.get('bag_note'):
            items.insert(0, f'**bag {r["bag_note"]}**')
        items.append(f'saturation: {r.get("saturation_source")}')
        if r.get('faults'):
            items.append(r.get('fault_free_note') or 'fault-free comparison: -')
        if r.get('streams_without_published_count'):
            items.append('no published count (loss check by the grid only): '
                         + ', '.join(r['streams_without_published_count']))
        per_run.append(items)
    common = [i for i in per_run[0] if all(i in items for items in per_run)] if per_run else []
    out = [f'- all runs: {"; ".join(common)}'] if len(per_run) > 1 and common else []
    for label, items in zip(labels, per_run, strict=True):
        rest = [i for i in items if i not in common] if out else items
        if rest:
            out.append(f'- `{label}`: ' + '; '.join(rest))
    return out


DEFINITIONS = (
    '*Columns*: methods. *EE error*: ground-truth end-effector position against the '
    "scenario's exact task path at the same sim time; *distance to path*: to its geometry. "
    "*Energy paid*: thrusters' actuator-disk (momentum-theory) power plus the joints' positive "
    'mechanical power, integrated; the comparison uses it (a thruster holding thrust at zero '
    'speed pays). *Effort index*: model-free cross-check. *peak demand/limit*: the '
    "allocation's demand before clipping over the limit; *time at limit*: share of applied "
    'samples within the at-limit band. Definitions, formulas and units: `docs/report.md`.')


# What the worker processes of ``--jobs`` inherit (forked): the model, then the runs.
_SHARED: dict[str, Any] = {}


def default_jobs() -> int:
    """Return the processes ``uvms report`` uses by default: one per CPU."""
    return os.cpu_count() or 1


def warm_up(plots: bool) -> None:
    """Load what the workers use (numba's cached kernels, pyplot) once, before they fork.

    ``make setup`` calls it too (``plots=False``), so that the first report after a
    setup compiles nothing.
    """
    import numpy as np

    from uvms_bringup import metrics, wire_kernels

    if plots:
        import matplotlib

        matplotlib.use('Agg')
        import matplotlib.pyplot  # noqa: F401

    wire_kernels.odometry_from_wire_rows(np.array([[0.0] * 6 + [1.0] + [0.0] * 6]))
    metrics.distance_to_polyline(np.zeros((1, 3)), np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]))


def _analyse_bag(bag: Path, band: float, limit_band: float, plots_dir: str | None
                 ) -> tuple[str, str, Any, dict[str, Any], list[Path]] | str:
    """Load one bag, compute its metrics and draw its command figure (a worker's task).

    Returns ``(scenario, method, run, metrics, command figures)``, or the message of a bag
    that cannot be read.
    """
    from uvms_bringup import report as rp
    from uvms_bringup.rundata import load_run

    try:
        run = load_run(bag)
    except (OSError, ValueError, KeyError) as exc:
        return f'uvms report: {bag}: cannot read the bag: {exc}'
    scenario = run.metadata.get('scenario', bag.parent.parent.name or 'run')
    method = run.metadata.get('method', bag.parent.name)
    model = _SHARED['model']
    res = rp.compute_metrics(run, model, recovery_band_m=band, at_limit_band=limit_band)
    figures: list[Path] = []
    if plots_dir:  # the command figure reads this run's numbers only (not the comparison)
        from uvms_bringup.plots_commands import command_figures

        figures = command_figures([run], [res], Path(plots_dir) / scenario, model)
    return scenario, method, run, res, figures


def _bag_bytes(bag: Path) -> float:
    """Size of a bag's files (bytes): the weight of its task."""
    return float(sum(f.stat().st_size for f in bag.glob('*.mcap'))) if bag.is_dir() else 0.0


def _draw(scenario: str, figure: str) -> list[Path]:
    """Draw one of :data:`plots.FIGURES` of one scenario (a worker's task)."""
    from uvms_bringup.plots import make_figures

    runs, results, out = _SHARED['groups'][scenario]
    return make_figures(runs, results, out, _SHARED['model'], only=(figure,))


def _map(fn: Any, tasks: Sequence[tuple[Any, ...]], jobs: int,
         weights: Sequence[float] | None = None) -> list[Any]:
    """``[fn(*task) for task in tasks]``, in order; in ``jobs`` forked processes if > 1.

    Forked, so that the workers inherit :data:`_SHARED` (the model, the loaded runs) and
    the imports instead of pickling or repeating them; each task's result comes back
    pickled. The heaviest tasks (``weights``) are handed out first, so that the last ones
    are short. The same functions on the same inputs: the same numbers either way.
    """
    jobs = min(jobs, len(tasks))
    if jobs <= 1:
        return [fn(*task) for task in tasks]
    from concurrent.futures import ProcessPoolExecutor
    import multiprocessing

    order = sorted(range(len(tasks)), key=lambda i: -(weights[i] if weights else 0.0))
    with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context('fork')) as pool:
        done = list(pool.map(fn, *zip(*(tasks[i] for i in order), strict=True)))
    out: list[Any] = [None] * len(tasks)
    for i, result in zip(order, done, strict=True):
        out[i] = result
    return out


def _scenario_figures(groups: dict[str, list[tuple[str, Any, dict[str, Any]]]],
                      plots_dir: str, jobs: int) -> dict[str, list[Path]]:
    """Draw every scenario's :func:`plots.make_figures`, one task per figure."""
    from uvms_bringup.plots import FIGURES

    _SHARED['groups'] = {
        scenario: ([run for _m, run, _r in items], [r for _m, _run, r in items],
                   Path(plots_dir) / scenario) for scenario, items in groups.items()}
    tasks = [(scenario, figure) for scenario in groups for figure in FIGURES]
    drawn = _map(_draw, tasks, jobs, [len(groups[scenario]) for scenario, _f in tasks])
    _SHARED.pop('groups')
    out: dict[str, list[Path]] = {scenario: [] for scenario in groups}
    for (scenario, _figure), paths in zip(tasks, drawn, strict=True):
        out[scenario] += paths
    return out


def summary_main(bags_args: Sequence[str], json_path: str | None, plots_dir: str | None,
                 markdown: str | None, *, recovery_band_m: float | None = None,
                 at_limit_band: float | None = None, jobs: int | None = None) -> int:
    """Write the grouped report; return the exit code.

    ``jobs``: processes (default :func:`default_jobs`); each bag is loaded, scored and its
    command figure drawn in one, then each scenario figure is drawn in one.
    """
    from uvms_bringup import report as rp

    bags = expand_bags(bags_args)
    if not bags:
        print(f'uvms report: no bags found in {", ".join(bags_args)}', file=sys.stderr)
        return 2
    jobs = default_jobs() if jobs is None else jobs
    _SHARED['model'] = rp.load_model()
    warm_up(bool(plots_dir))
    band = rp.RECOVERY_BAND_M if recovery_band_m is None else recovery_band_m
    limit_band = rp.AT_LIMIT_BAND if at_limit_band is None else at_limit_band
    analysed = _map(_analyse_bag, [(bag, band, limit_band, plots_dir) for bag in bags], jobs,
                    [_bag_bytes(bag) for bag in bags])
    failed = next((a for a in analysed if isinstance(a, str)), None)
    if failed is not None:
        print(failed, file=sys.stderr)
        return 2
    # The fault-free twin may be another scenario's run: compare across all bags.
    rp.compare_fault_free([x[2] for x in analysed], [x[3] for x in analysed])
    rp.warn_truncated([x[3] for x in analysed])
    groups: dict[str, list[tuple[str, Any, dict[str, Any]]]] = {}
    commands: dict[str, list[Path]] = {}
    for scenario, method, run, res, figures in analysed:
        groups.setdefault(scenario, []).append((method, run, res))
        commands.setdefault(scenario, []).extend(figures)
    figures = _scenario_figures(groups, plots_dir, jobs) if plots_dir else {}
    md = _markdown(groups, {s: [*figures.get(s, []), *commands[s]] for s in groups}
                   if plots_dir else {}, markdown)
    nested = {scenario: dict(zip([m for m, _run, _r in items],
                                 rp.to_json([r for _m, _run, r in items]).values(),
                                 strict=True)) for scenario, items in groups.items()}
    _write_outputs(nested, md, json_path, markdown)
    return 0


def _markdown(groups: dict[str, list[tuple[str, Any, dict[str, Any]]]],
              figures: dict[str, list[Path]], markdown: str | None) -> list[str]:
    """Print each scenario's table and figures; return the report's markdown lines."""
    from uvms_bringup import report as rp

    md = ['# UVMS runs: the paper\'s Section 3', '',
          'Generated by `uvms report` from the bags alone (no re-simulation). Metric '
          'definitions: `docs/report.md`.', '', DEFINITIONS, '']
    for scenario, items in groups.items():
        results = [r for _m, _run, r in items]
        labels = [m for m, _run, _r in items]
        print(f'\n== {scenario}')
        rp.print_table(results)
        md += [f'## {scenario}', '', _markdown_table(results, labels), '',
               *_notes(results, labels), '']
        if scenario in figures:
            for fig in figures[scenario]:
                rel = fig.relative_to(Path(markdown).parent) if markdown else fig
                md.append(f'![{fig.stem}]({rel})')
                print(f'figure: {fig}')
            md.append('')
    return md


def _write_outputs(nested: dict[str, dict[str, Any]], md: list[str], json_path: str | None,
                   markdown: str | None) -> None:
    """Write the metrics JSON and the markdown report where asked."""
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(nested, indent=2) + '\n', encoding='utf-8')
        print(f'metrics: {json_path}')
    if markdown:
        Path(markdown).parent.mkdir(parents=True, exist_ok=True)
        Path(markdown).write_text('\n'.join(md) + '\n', encoding='utf-8')
        print(f'report: {markdown}')
