"""The benchmark runner's protocol (benchmarks/README.md) on a throwaway module."""

import subprocess
import sys

import uvms_testing as ut


def test_runner_merges_entries_and_survives_a_failing_module(tmp_path):
    (tmp_path / 'bench_good.py').write_text(
        'def run():\n'
        "    return [{'name': 'thing per call', 'value': 1.5, 'unit': 'us', 'note': 'n'}]\n"
    )
    (tmp_path / 'bench_bad.py').write_text('def run():\n    raise RuntimeError("boom")\n')
    out_md = tmp_path / 'RESULTS.md'
    proc = subprocess.run(
        [sys.executable, str(ut.REPO / 'benchmarks' / 'run.py'), '--bench-dir', str(tmp_path),
         '--output', str(out_md)],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr  # benchmarks never gate
    text = out_md.read_text()
    assert '| thing per call | 1.5 | us | n |' in text
    assert 'bench_bad' in text and 'boom' in text
