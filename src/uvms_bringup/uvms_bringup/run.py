"""What ``uvms run`` does, as functions: resolve a scenario, run each method, summarize."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterator, Sequence
import contextlib
from dataclasses import dataclass
import json
from pathlib import Path
import subprocess
import sys
from typing import Any

from uvms_bringup import params as params_mod
from uvms_bringup.scenario import load_scenario, Scenario, ScenarioError
from uvms_msgs_py import paths


@dataclass(frozen=True)
class RunSummary:
    """One finished run (one scenario, one method)."""

    scenario: str
    method: str
    mode: str
    run_dir: Path
    wall_time_s: float
    sim_time_s: float
    missed_deadlines: int | None = 0
    verdict: str = 'ok: no missed deadline'

    @property
    def real_time_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else float('nan')


def resolve_installed(value: str, folder: str, kind: str,
                      error: type[ValueError] = ScenarioError) -> Path:
    """Return a file given as a path, or by the name of one installed under ``folder``.

    ``folder`` is below ``share/uvms_bringup/config/`` (``scenarios``, ``campaigns``);
    ``kind`` names the file in messages; ``error`` is the exception raised.
    """
    candidate = Path(value)
    if candidate.suffix in ('.yaml', '.yml') or candidate.exists():
        if not candidate.is_file():
            raise error(f'{value}: no such {kind} file')
        return candidate
    try:
        installed = paths.package_config_dir('uvms_bringup') / folder / f'{value}.yaml'
    except paths.ConfigNotFoundError as exc:
        raise error(f'{value}: not a file, and uvms_bringup is not installed '
                    f'({exc})') from exc
    if not installed.is_file():
        known = sorted(p.stem for p in installed.parent.glob('*.yaml'))
        raise error(f'{value}: not a file nor an installed {kind} '
                    f'(installed: {", ".join(known) or "none"})')
    return installed


def resolve_scenario(value: str) -> Path:
    """Return the scenario file: a path, or an installed scenario's name."""
    return resolve_installed(value, 'scenarios', 'scenario')


def git_revision() -> str:
    """Return the project's git revision (``unknown`` outside a checkout)."""
    here = Path(__file__).resolve()
    for base in (Path.cwd(), *here.parents):
        if (base / '.git').exists():
            try:
                rev = subprocess.run(['git', 'rev-parse', 'HEAD'], cwd=base, capture_output=True,
                                     text=True, timeout=10, check=True).stdout.strip()
                dirty = subprocess.run(['git', 'status', '--porcelain', '--untracked-files=no'],
                                       cwd=base, capture_output=True, text=True,
                                       timeout=10).stdout.strip()
                return rev + ('-dirty' if dirty else '')
            except (OSError, subprocess.SubprocessError):
                return 'unknown'
    return 'unknown'


@contextlib.contextmanager
def progress_bar(enabled: bool, label: str) -> Iterator[Callable[[float, float], None]]:
    """Yield a ``(sim_time, end_time)`` callback that drives a rich progress bar."""
    if not enabled:
        yield lambda _t, _end: None
        return
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    columns = (TextColumn('[bold]{task.description}'), BarColumn(),
               TextColumn('sim {task.completed:7.2f} / {task.total:.2f} s'),
               TimeElapsedColumn())
    with Progress(*columns, transient=False) as bar:
        task = bar.add_task(label, total=None)

        def update(t: float, end: float) -> None:
            bar.update(task, completed=min(t, end), total=end)

        yield update


def end_before_planning(scenario: Scenario, method: str) -> float | None:
    """Return the run's end (s) where it is known before planning, else None.

    Known when the period is fixed (``time_scaling: none``): the planner's own phase grid
    (:func:`uvms_planner.planner.phase_timing`) gives the lead-in and, for a run of all
    the plan's periods, the lead-out, as :func:`uvms_bringup.params.run_end` reads them
    off the plan; rounded to the control grid as the run's end is. ``auto`` and
    ``auto_common`` choose the period by planning: None.
    """
    if scenario.time_scaling != 'none':
        return None
    from uvms_bringup.validate import planner_core_parameters
    import uvms_planner
    from uvms_planner.planner import phase_timing

    values = uvms_planner.PlannerConfig().to_parameters()
    values.update(planner_core_parameters(
        params_mod._planner_with_overrides(scenario, method))[0])
    try:
        config = uvms_planner.PlannerConfig.from_parameters(values)
    except (ValueError, TypeError, KeyError):
        return None  # planning names the bad field
    if config.time_scaling != 'none':
        return None
    period = float(config.path_period)
    timing = phase_timing(config, period)
    start = float(config.start_time)
    if start < 0.0:  # the first measured state's time: known only at run time
        return None
    if scenario.duration_periods >= config.periods - 1e-9:
        end = start + (timing.n_in + timing.n_periodic + timing.n_out) * timing.dt
    else:
        end = start + timing.n_in * timing.dt + scenario.duration_periods * period
    return round(end * scenario.control_rate_hz) / scenario.control_rate_hz


def refuse_late_events(scenario: Scenario, methods: Sequence[str]) -> None:
    """Raise :class:`ScenarioError` for an event after the run's end, before planning.

    Where the end is known before planning (:func:`end_before_planning`); elsewhere
    :func:`uvms_bringup.params.node_parameters` refuses it after planning.
    """
    for method in methods:
        end = end_before_planning(scenario, method)
        if end is None:
            continue
        late = [e for e in scenario.events if e.at > end + 1e-9]
        if late:
            raise ScenarioError(f'scenario.events: {late[0].describe()} is after the run '
                                f'ends at t = {end:.3f} s ({method}; known before planning: '
                                'time_scaling none)')


def run_scenario(scenario: Scenario, methods: Sequence[str], out: Path, in_process: bool,
                 show_progress: bool = True, log: Callable[[str], None] = print,
                 fail_on_missed_deadlines: bool = False,
                 responses: Sequence[str] | None = None) -> list[RunSummary]:
    """Run ``scenario`` once per method; return the summaries (raises on failure).

    ``responses``: run only the scenario's ``fault_response`` entries named here
    (default: every entry; ``uvms run --fault-response``).

    ``fail_on_missed_deadlines``: a graph run whose simulator counted a missed deadline
    (``run.json`` ``missed_deadlines``; real time: a period run on a stale command) raises
    :class:`~uvms_bringup.harness.RunError` after its bag is finished.
    """
    from uvms_bringup import harness

    revision = git_revision()
    summaries = []
    variants = params_mod.run_variants(scenario, methods, responses)
    if not variants:
        raise ScenarioError(f'{scenario.name}: fault_response {list(scenario.fault_response)} '
                            f'has none of {list(responses or [])} (--fault-response)')
    refuse_late_events(scenario, methods)  # seconds of planning saved where it can
    # Every method's parameters are validated (and planned) before the first run starts.
    prepared = [(name, method, params_mod.node_parameters(
        scenario, method, out / scenario.name / name, revision, response))
        for name, method, response in variants]
    for name, _method, node_params in prepared:
        run_dir = out / scenario.name / name
        metadata = params_mod.run_metadata(scenario, name, revision)
        end = params_mod.end_time(scenario, node_params)
        label = f'{scenario.name}/{name}'
        mode = 'in_process' if in_process else scenario.timing
        log(f'== {label} ({mode}) -> {run_dir}')
        infeasible = _infeasibility_line(node_params)
        if infeasible:
            log(f'   {infeasible}')
        res = _execute(scenario, run_dir, node_params, (metadata, end, label, mode),
                       show_progress, log)
        # in process the loop cannot miss a deadline: every command is computed in line
        missed = getattr(res, 'missed_deadlines', 0)
        verdict = getattr(res, 'verdict', '') or 'ok: no missed deadline'
        summary = RunSummary(scenario.name, name, mode, run_dir, res.wall_time_s,
                             res.sim_time_s, missed, verdict)
        log(f'   {summary.sim_time_s:.2f} s simulated in {summary.wall_time_s:.2f} s wall: '
            f'{summary.real_time_factor:.1f}x real time; {verdict}')
        if fail_on_missed_deadlines and missed:
            raise harness.RunError(f'{label}: {verdict} (--fail-on-missed-deadlines; '
                                   f'{run_dir / "run.json"})')
        summaries.append(summary)
    return summaries


def _execute(scenario: Scenario, run_dir: Path, node_params: Any,
             run: tuple[dict[str, Any], float, str, str], show_progress: bool,
             log: Callable[[str], None]) -> Any:
    """Run one prepared run in process or as a graph; return its result, the bag finished.

    ``run``: the bag's metadata, the run's end (s), its label and mode (``in_process``,
    ``lockstep`` or ``realtime``).
    """
    from uvms_bringup import harness, inprocess

    metadata, end, label, mode = run
    _clear_bag(run_dir)
    with progress_bar(show_progress, label) as update:
        if mode == 'in_process':
            res: Any = inprocess.run_in_process(run_dir, node_params, list(scenario.events),
                                                end, metadata, update)
        else:
            res = harness.run_graph(run_dir, node_params, list(scenario.events), end,
                                    params_mod.actuator_order(node_params),
                                    scenario.timing == 'lockstep', update, log)
            params_mod.finish_bag_metadata(run_dir / 'bag', res.wall_time_s, res.sim_time_s)
    # the grid of the report's loss check (docs/report.md, "Lost messages")
    # and how it was stepped (the report's run row): in_process, lockstep or realtime
    _add_bag_metadata(run_dir / 'bag', {'control_period_s': repr(scenario.control_period_s),
                                        'verdict': getattr(res, 'verdict', '') or 'ok',
                                        'mode': mode})
    return res


def _infeasibility_line(node_params: Any) -> str:
    """Return the planner's one line on an infeasible plan of this run ('' when feasible)."""
    from uvms_planner.planner import infeasibility_line

    planned = node_params.get('_run', {}).get('planned')
    return infeasibility_line(planned[0]) if planned else ''


def _add_bag_metadata(bag_dir: Path, values: dict[str, object]) -> None:
    from uvms_bringup import bag

    if (bag_dir / 'metadata.yaml').is_file():
        bag.update_metadata(bag_dir, values)


def _clear_bag(run_dir: Path) -> None:
    import shutil

    bag = run_dir / 'bag'
    if bag.exists():
        shutil.rmtree(bag)


def run_cli(args: argparse.Namespace) -> str | None:
    """``uvms run``: returns an error string or None."""
    from uvms_bringup.campaign_plans import plans_from
    from uvms_bringup.harness import RunError

    try:
        path = resolve_scenario(args.scenario)
        scenario = load_scenario(path, params_mod.model_actuators_for(path))
    except ScenarioError as exc:
        return str(exc)
    methods = args.method or list(scenario.methods)
    cache = getattr(args, 'plan_cache', None)
    try:
        with plans_from(Path(cache) if cache else None):
            summaries = run_scenario(scenario, methods, Path(args.out), args.in_process,
                                     show_progress=not args.no_progress
                                     and sys.stderr.isatty(),
                                     fail_on_missed_deadlines=getattr(
                                         args, 'fail_on_missed_deadlines', False),
                                     responses=getattr(args, 'fault_response', None))
    except (RunError, ScenarioError, ValueError) as exc:
        return str(exc)
    for s in summaries:
        print(f'{s.scenario}/{s.method}: wall {s.wall_time_s:.2f} s, sim {s.sim_time_s:.2f} s, '
              f'real-time factor {s.real_time_factor:.1f}x, {s.verdict}, '
              f'bag {s.run_dir / "bag"}')
    index = Path(args.out) / scenario.name / 'runs.json'
    index.write_text(json.dumps([{
        'scenario': s.scenario, 'method': s.method, 'mode': s.mode, 'run_dir': str(s.run_dir),
        'wall_time_s': s.wall_time_s, 'sim_time_s': s.sim_time_s,
        'real_time_factor': s.real_time_factor, 'missed_deadlines': s.missed_deadlines,
        'verdict': s.verdict} for s in summaries], indent=2))
    return None


__all__ = ['RunSummary', 'end_before_planning', 'refuse_late_events', 'resolve_scenario',
           'run_cli', 'run_scenario']
