"""``uvms report DIR --markdown FILE``: several scenarios' runs into one report.

A directory argument stands for every bag below it (``<dir>/<scenario>/<method>/bag``).
Runs are grouped by their bag's ``scenario`` metadata; each scenario gets a side-by-side
table (methods as columns) and its own figures. ``--json`` then writes
``{scenario: {method: metrics}}``.
"""

from __future__ import annotations

from collections.abc import Sequence
import json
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


def summary_main(bags_args: Sequence[str], json_path: str | None, plots_dir: str | None,
                 markdown: str | None, *, recovery_band_m: float | None = None,
                 at_limit_band: float | None = None) -> int:
    """Write the grouped report; return the exit code."""
    from uvms_bringup import report as rp
    from uvms_bringup.rundata import load_run

    bags = expand_bags(bags_args)
    if not bags:
        print(f'uvms report: no bags found in {", ".join(bags_args)}', file=sys.stderr)
        return 2
    model = rp.load_model()
    band = rp.RECOVERY_BAND_M if recovery_band_m is None else recovery_band_m
    limit_band = rp.AT_LIMIT_BAND if at_limit_band is None else at_limit_band
    loaded: list[tuple[str, str, Any, dict[str, Any]]] = []
    for bag in bags:
        try:
            run = load_run(bag)
        except (OSError, ValueError, KeyError) as exc:
            print(f'uvms report: {bag}: cannot read the bag: {exc}', file=sys.stderr)
            return 2
        scenario = run.metadata.get('scenario', bag.parent.parent.name or 'run')
        method = run.metadata.get('method', bag.parent.name)
        loaded.append((scenario, method, run, rp.compute_metrics(
            run, model, recovery_band_m=band, at_limit_band=limit_band)))
    # The fault-free twin may be another scenario's run: compare across all bags.
    rp.compare_fault_free([x[2] for x in loaded], [x[3] for x in loaded])
    rp.warn_truncated([x[3] for x in loaded])
    groups: dict[str, list[tuple[str, Any, dict[str, Any]]]] = {}
    for scenario, method, run, res in loaded:
        groups.setdefault(scenario, []).append((method, run, res))
    nested: dict[str, dict[str, Any]] = {}
    md = ['# UVMS runs: the paper\'s Section 3', '',
          'Generated by `uvms report` from the bags alone (no re-simulation). Metric '
          'definitions: `docs/report.md`.', '', DEFINITIONS, '']
    for scenario, items in groups.items():
        results = [r for _m, _run, r in items]
        labels = [m for m, _run, _r in items]
        print(f'\n== {scenario}')
        rp.print_table(results)
        flat = rp.to_json(results)
        nested[scenario] = dict(zip(labels, flat.values(), strict=True))
        md += [f'## {scenario}', '', _markdown_table(results, labels), '',
               *_notes(results, labels), '']
        if plots_dir:
            from uvms_bringup.plots import make_figures

            out = Path(plots_dir) / scenario
            from uvms_bringup.plots_commands import command_figures

            runs_ = [run for _m, run, _r in items]
            figures = [*make_figures(runs_, results, out, model),
                       *command_figures(runs_, results, out, model)]
            for fig in figures:
                rel = fig.relative_to(Path(markdown).parent) if markdown else fig
                md.append(f'![{fig.stem}]({rel})')
                print(f'figure: {fig}')
            md.append('')
    _write_outputs(nested, md, json_path, markdown)
    return 0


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
