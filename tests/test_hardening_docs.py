"""Issue #17.8: the ParallelEnv snippet of docs/scenarios.md (once the README's) runs as written, reliability.md
has no stale gap, and the planning metric documents exactly how its ego yaw differs from SparseDrive's."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np

from focalad_rl.metrics import planning
from focalad_rl.metrics.planning import yaw_from_trajectory

ROOT = Path(__file__).resolve().parents[1]


def _docs_snippet() -> str:
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "scenarios.md").read_text(), flags=re.DOTALL)
    return next(b for b in blocks if "ParallelEnv" in b)


def test_docs_parallel_env_snippet_runs_as_a_script(tmp_path):
    """Spawned workers re-import the script: without the ``__main__`` guard they would start workers again."""
    snippet = _docs_snippet()
    guarded = 'if __name__ == "__main__":' in snippet
    use = "penv.rollout(2, break_when_any_done=False); penv.close(); print('ok')"
    script = tmp_path / "snippet.py"
    script.write_text(snippet + ("    " if guarded else "") + use + "\n")
    done = subprocess.run([sys.executable, str(script)], check=False, capture_output=True, text=True, timeout=400,
                          cwd=tmp_path)
    assert guarded, "the snippet must guard its entry point"
    assert done.returncode == 0 and done.stdout.strip().endswith("ok"), done.stderr[-2000:]


def test_reliability_md_has_no_stale_gap():
    text = (ROOT / "docs" / "reliability.md").read_text()
    assert "Gap (not mine to fix" not in text
    assert "CheckpointError" in text and "one line `error: ...` and exits 2" in text


def _sparsedrive_yaw(xy: np.ndarray) -> np.ndarray:
    """SparseDrive's ``get_yaw`` in our frame (straight ahead = 0 here, pi/2 there): central differences."""
    if np.linalg.norm(xy[-1] - xy[0]) < 0.5:
        return np.zeros(len(xy))
    cat = np.concatenate([np.zeros((1, 2)), xy])
    yaw = np.zeros(len(xy) + 1)
    yaw[1:-1] = np.arctan2(cat[2:, 1] - cat[:-2, 1], cat[2:, 0] - cat[:-2, 0])
    yaw[-1] = np.arctan2(cat[-1, 1] - cat[-2, 1], cat[-1, 0] - cat[-2, 0])
    return yaw[1:]


def test_the_documented_yaw_difference_is_the_measured_one():
    doc = planning.__doc__
    assert "except for the ego yaw" in doc and "*backward* differences" in doc and "*central* differences" in doc
    t = 0.5 * np.arange(1, 7)
    straight = np.stack([25 * t, 0 * t], axis=-1)
    np.testing.assert_allclose(yaw_from_trajectory(straight), _sparsedrive_yaw(straight))  # "agree exactly"
    lateral = 3.5 * (t / 3 - np.sin(2 * np.pi * t / 3) / (2 * np.pi))  # a smooth lane change over 3 s
    for speed, stated in ((25, "1.1° at 25 m/s"), (10, "2.8° at 10 m/s")):
        xy = np.stack([speed * t, lateral], axis=-1)
        gap = np.degrees(np.abs(yaw_from_trajectory(xy) - _sparsedrive_yaw(xy)))
        assert f"{gap.max():.1f}° at {speed} m/s" == stated and stated in doc
        assert np.flatnonzero(gap > 1e-9).tolist() == [0, 1, 3, 4]  # "points 1, 2, 4 and 5 of 6 differ"


def test_reliability_md_quotes_the_measured_resume_bound():
    """Issue #17.6: the bound in reliability.md is the one experiments/resume_bound/summary.md computed."""
    results = ROOT / "experiments" / "resume_bound"
    bound = next(line for line in (results / "summary.md").read_text().splitlines() if line.startswith("Bound"))
    failure, score, ret, spread_failure, spread_return = re.findall(r"[-+]?\d+\.?\d*", bound.split(":", 1)[1])
    text = " ".join((ROOT / "docs" / "reliability.md").read_text().split())
    assert f"differs from the uninterrupted one's by at most {failure} points" in text
    assert f"driving score by at most {score}" in text and f"by at most {ret};" in text
    assert f"differ among themselves by {spread_failure} points of failure and {spread_return} in return" in text
    for name in ("run.sh", "closed_loop.json", "finetune_s0-resumed.json", "stop_s2.txt"):
        assert (results / name).is_file(), name
