"""The cell processes of a campaign's workers: run cells one after another, survive crashes.

A Dask worker hands each cell to :func:`execute_cell`, which runs it in a long-lived
:class:`CellProcess` (``python -m uvms_bringup.campaign serve FD``, :func:`serve`):
imports, numba's cache and the plans are loaded once per worker, a cell that crashes or
hangs takes only its process with it and is reported as ``crashed``.
"""

from __future__ import annotations

import atexit
import contextlib
import json
import os
from pathlib import Path
import select
import subprocess
import sys
import threading
import time
from typing import Any

from uvms_bringup.analysis import json_safe
from uvms_bringup.campaign_metrics import cell_metrics
from uvms_bringup.campaign_plans import plans_from
from uvms_bringup.campaign_spec import RESULT_FILE
from uvms_bringup.scenario import scenario_from_dict


class CellProcess:
    """A long-lived child process that runs cells one after another.

    ``python -m uvms_bringup.campaign serve FD`` reads the path of a cell description per
    line on its standard input, runs the cell (output into the cell's ``cell.log``) and
    answers one line on the pipe ``FD``. A Dask worker keeps one per thread (see
    :func:`execute_cell`), so the imports, numba's cache loads and the planner's memo are
    paid once per worker instead of once per cell. A cell that kills the process (a
    crash in compiled code, an exit) or runs past its time limit (the process is then
    killed) is reported as that cell's crash; the next cell starts a fresh process.
    """

    def __init__(self) -> None:
        self._proc: subprocess.Popen[bytes] | None = None
        self._reply = -1

    def _start(self) -> None:
        env = dict(os.environ)
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        r, w = os.pipe()
        try:
            self._proc = subprocess.Popen(
                [sys.executable, '-m', 'uvms_bringup.campaign', 'serve', str(w)],
                stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                env=env, pass_fds=(w,))
        except BaseException:
            os.close(r)
            raise
        finally:
            os.close(w)
        self._reply = r

    @property
    def pid(self) -> int | None:
        """Process id of the running cell process (``None`` before the first cell)."""
        return None if self._proc is None else self._proc.pid

    def run(self, desc: Path, timeout_s: float) -> tuple[int | None, str]:
        """Run the cell described in ``desc``; return ``(exit code, reason)``.

        ``(0, '')`` when the process answered (the cell wrote its result); otherwise the
        process is gone: ``(code, '')`` when it died (negative: the signal), ``(None,
        'timed out ...')`` when it was killed at ``timeout_s`` (s).
        """
        if self._proc is None or self._proc.poll() is not None:
            self.close()
            self._start()
        proc = self._proc
        assert proc is not None and proc.stdin is not None
        deadline = time.monotonic() + timeout_s
        try:
            proc.stdin.write(f'{desc}\n'.encode())
            proc.stdin.flush()
        except OSError:  # died before it read the cell: reported by the wait below
            pass
        answer = b''
        while True:
            left = deadline - time.monotonic()
            if left <= 0.0:
                self.close()
                return None, f'timed out after {timeout_s:g} s'
            ready, _, _ = select.select([self._reply], [], [], left)
            if not ready:
                continue
            chunk = os.read(self._reply, 256)
            if not chunk:  # end of file: the process died
                rc = proc.wait()
                self.close()
                return rc, ''
            answer += chunk
            if answer.endswith(b'\n'):
                return 0, ''

    def close(self) -> None:
        """Stop the process (if it runs) and release its pipes."""
        proc, self._proc = self._proc, None
        if proc is not None:
            if proc.poll() is None:
                proc.kill()
            proc.wait()
            if proc.stdin is not None:
                with contextlib.suppress(OSError):
                    proc.stdin.close()
        if self._reply >= 0:
            os.close(self._reply)
            self._reply = -1


# The idle cell processes of this (Dask worker) process; one per concurrently running task.
_IDLE: list[CellProcess] = []
_IDLE_LOCK = threading.Lock()


@atexit.register
def _close_idle() -> None:
    with _IDLE_LOCK:
        while _IDLE:
            _IDLE.pop().close()


def execute_cell(payload: dict[str, Any], cell_proc: CellProcess | None = None
                 ) -> dict[str, Any]:
    """Run one cell in a cell process; return its result (never raises for a run failure).

    This is the function the Dask workers run: it writes the cell's description, hands it
    to ``cell_proc`` (default: an idle :class:`CellProcess` of this worker, started on
    first use, then kept) and collects the result file the cell writes. A crash, a
    timeout or a missing result becomes ``status: crashed`` with the reason and the last
    lines of the cell's log. ``cell_pid`` is the process that ran it.
    """
    out = Path(payload['run_dir'])
    out.mkdir(parents=True, exist_ok=True)
    desc = out / 'cell.json'
    desc.write_text(json.dumps(payload, indent=1))
    (out / RESULT_FILE).unlink(missing_ok=True)
    log = out / 'cell.log'
    log.write_text('')
    start = time.monotonic()
    pooled = cell_proc is None
    if cell_proc is None:
        with _IDLE_LOCK:
            cell_proc = _IDLE.pop() if _IDLE else CellProcess()
    try:
        rc, reason = cell_proc.run(desc, float(payload['timeout_s']))
        pid = cell_proc.pid if rc == 0 else None
    finally:
        if pooled:
            with _IDLE_LOCK:
                _IDLE.append(cell_proc)
    try:
        result = json.loads((out / RESULT_FILE).read_text())
    except (OSError, ValueError):
        tail = log.read_text(errors='replace').strip().splitlines()[-5:]
        died = f'killed by signal {-rc}' if rc is not None and rc < 0 else f'exit code {rc}'
        result = {'status': 'crashed',
                  'reason': reason or f'{died}, no result: ' + ' | '.join(tail)}
    result.update({'cell_id': payload['cell_id'], 'fault_class': payload['fault_class'],
                   'case': payload['case'], 'method': payload['method'],
                   'seed': payload['seed'], 'cell_wall_s': time.monotonic() - start,
                   'cell_pid': pid})
    return result


def serve(reply_fd: int) -> int:
    """``python -m uvms_bringup.campaign serve FD``: run the cells named on stdin, in turn.

    Each cell's output (Python's and the libraries' own, file descriptors 1 and 2) goes
    to its ``cell.log``; one line on ``FD`` tells the worker it is done. Ends at the end
    of stdin, or when the worker that started it is gone.
    """
    parent = os.getppid()

    def orphaned() -> None:  # the worker died mid-cell: do not finish it for nobody
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(3)

    threading.Thread(target=orphaned, daemon=True).start()
    reply = os.fdopen(reply_fd, 'wb', buffering=0)
    quiet = os.open(os.devnull, os.O_WRONLY)
    for line in sys.stdin.buffer:
        desc = Path(line.decode().strip())
        payload = json.loads(desc.read_text())
        sys.stdout.flush()
        sys.stderr.flush()
        log = os.open(Path(payload['run_dir']) / 'cell.log',
                      os.O_WRONLY | os.O_CREAT | os.O_APPEND)
        os.dup2(log, 1)
        os.dup2(log, 2)
        os.close(log)
        print(f'cell process {os.getpid()}: {payload["cell_id"]}', flush=True)
        try:
            with plans_from(Path(payload['plans_dir']) if payload.get('plans_dir') else None):
                run_cell_here(payload)
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(quiet, 1)
            os.dup2(quiet, 2)
        reply.write(b'done\n')
    return 0


def run_cell_here(payload: dict[str, Any]) -> None:
    """Run the cell of ``payload`` in this process; write its ``result.json``."""
    run_dir = Path(payload['run_dir'])
    from uvms_bringup import params as params_mod
    from uvms_bringup.run import run_scenario

    doc = payload['scenario']
    actuators = params_mod.model_actuators_for(Path(payload['base_source']))
    result: dict[str, Any]
    try:
        scenario = scenario_from_dict(doc, payload['scenario_name'], payload['base_source'],
                                      actuators)
        summaries = run_scenario(scenario, [payload['method']], run_dir,
                                 payload['mode'] == 'in_process', show_progress=False)
        bag = summaries[0].run_dir / 'bag'
        result = {'status': 'ok', 'bag': str(bag), 'wall_time_s': summaries[0].wall_time_s,
                  'sim_time_s': summaries[0].sim_time_s,
                  'cell_key': payload.get('cell_key', '')}
        result.update(cell_metrics(bag, payload['recovery_band_m'], scenario.events,
                                   scenario.fault_detection_delay_s,
                                   scenario.control_period_s))
    except Exception as exc:  # noqa: BLE001 - every failure of a cell is its result
        result = {'status': 'crashed', 'reason': f'{type(exc).__name__}: {exc}'}
    tmp = run_dir / (RESULT_FILE + '.tmp')
    tmp.write_text(json.dumps(json_safe(result), indent=1))
    tmp.replace(run_dir / RESULT_FILE)
