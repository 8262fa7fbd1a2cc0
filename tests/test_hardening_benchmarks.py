"""Issue #17.9: every script in benchmarks/ starts and finishes from a fresh clone (no data/, another working
directory), with its smallest options."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SMALLEST = {
    "ppo_speed.py": ["--json", "--frames", "32", "--envs", "1"],
    "env_speed.py": ["--json", "--episodes", "1", "--repeats", "1", "--max-steps", "2", "--substeps", "3",
                     "--env-ids", "focalad/nominal-v0"],
    "model_speed.py": ["--json", "--runs", "2", "--warmup", "1", "--batch", "2", "--train-steps", "1"],
    "scenario_bite.py": ["--seeds", "1", "--workers", "1"],
    "collect_scaling.py": ["--backends", "single", "--repeats", "1", "--batches", "1", "--steps", "4"],
    "mine_speed.py": ["--seeds", "1", "--budget", "1", "--workers", "1", "--scenarios", "cut-in"],
    "memory_soak.py": ["--minutes", "0.05", "--interval", "1", "--tiny", "--set", "duration=3.0", "--set",
                       "ppo.frames_per_batch=16", "--set", "ppo.minibatch_size=8", "--set", "threads=1",
                       "--set", "device=cpu"],
}


def _run(script: str, args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.run([sys.executable, str(ROOT / "benchmarks" / script), *args], check=False, cwd=cwd,
                          env=env, capture_output=True, text=True, timeout=600)


def test_every_benchmark_script_is_covered():
    scripts = {p.name for p in (ROOT / "benchmarks").glob("*.py") if not p.name.startswith("_")}
    assert scripts == set(SMALLEST)


@pytest.mark.parametrize("script", sorted(SMALLEST))
def test_benchmark_runs_from_a_fresh_clone(script, tmp_path):
    done = _run(script, SMALLEST[script], tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    json.loads(done.stdout.strip().splitlines()[-1])  # the last line is the JSON summary
    assert not any(tmp_path.iterdir()), "nothing written into the working directory"

