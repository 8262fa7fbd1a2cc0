"""The evaluation protocol's blocks: every seed range of the project in one place, and the test log.

Two blocks of episodes, disjoint from each other and from everything else:

* ``validation``: closed-loop seeds 500_000 … 599_999 and mining base seeds 600_000 … 649_999. Every choice is
  made here: recipes, weights, thresholds, rules, checkpoints.
* ``test``: closed-loop seeds 800_000 … 899_999 and mining base seeds 650_000 … 699_999. Played once per shipped
  checkpoint, by ``focalad-rl evaluate --protocol test`` (at least :data:`TEST_MIN_EPISODES` episodes per
  scenario) or ``focalad-rl mine --protocol test``; each such run appends one line to the test log
  (:data:`TEST_LOG`, JSON lines, committed), so how often the test block was looked at is on record.

:data:`RESERVED_SEEDS` names every range another part of the project uses, [low, high): training and dataset
validation (``focalad-rl collect``), the two blocks, the fine-tuning pool's mining bases and the scenario
benchmark. A closed-loop evaluation range must lie inside one block's closed-loop seeds or overlap none of them
(:func:`check_evaluation_seeds`); the test block's only when asked for by name.
"""

from __future__ import annotations

import datetime
import json
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

TEST_MIN_EPISODES = 100  # per scenario: a 10 % rate then has a Wilson interval about ±6 pp wide
TEST_LOG = "docs/results/test_log.jsonl"


@dataclass(frozen=True)
class Block:
    """One protocol block: closed-loop episode seeds and mining base seeds, each [low, high)."""

    name: str
    closed_loop: tuple[int, int]
    mining: tuple[int, int]

    def contains(self, which: str, low: int, high: int) -> bool:
        """Whether seeds ``low`` … ``high - 1`` lie inside this block's ``which`` ("closed_loop" or "mining")."""
        a, b = getattr(self, which)
        return a <= low and high <= b


BLOCKS = {"validation": Block("validation", (500_000, 600_000), (600_000, 650_000)),
          "test": Block("test", (800_000, 900_000), (650_000, 700_000))}

RESERVED_SEEDS: dict[str, tuple[int, int]] = {
    "training": (0, 100_000), "dataset validation": (100_000, 300_000),
    "validation closed-loop": BLOCKS["validation"].closed_loop, "validation mining": BLOCKS["validation"].mining,
    "test mining": BLOCKS["test"].mining, "mining for training": (700_000, 800_000),
    "test closed-loop": BLOCKS["test"].closed_loop, "scenario benchmark": (900_000, 10**12)}
_CLOSED_LOOP_RANGES = {"validation closed-loop": "validation", "test closed-loop": "test"}


def block(name: str) -> Block:
    """The block called ``name``; one-line ``ValueError`` naming the known ones."""
    if name not in BLOCKS:
        raise ValueError(f"protocol block {name!r} is not one of {', '.join(BLOCKS)}")
    return BLOCKS[name]


def check_evaluation_seeds(low: int, high: int, allow_test: bool = False) -> None:
    """Refuse closed-loop seeds ``low`` … ``high - 1`` unless they lie inside one block's closed-loop seeds or
    overlap no reserved range; inside the test block only with ``allow_test``. One-line ``ValueError``."""
    overlapped = []
    for what, (a, b) in RESERVED_SEEDS.items():
        if not (low < b and a < high):
            continue
        inside = a <= low and high <= b
        if inside and _CLOSED_LOOP_RANGES.get(what) == "validation":
            return
        if inside and _CLOSED_LOOP_RANGES.get(what) == "test":
            if allow_test:
                return
            raise ValueError(f"closed-loop seeds {low} … {high - 1} are the test block's ({a} … {b - 1}): only "
                             "`focalad-rl evaluate --protocol test` plays them, and logs it")
        overlapped.append(f"the {what} seeds {a} … {b - 1}")
    if overlapped:
        raise ValueError(f"closed-loop seeds {low} … {high - 1} overlap {' and '.join(overlapped)}")


def check_mining_seeds(name: str, seeds: Sequence[int]) -> None:
    """Refuse mining base seeds outside block ``name``'s mining bases (one-line ``ValueError``)."""
    blk = block(name)
    low, high = min(seeds), max(seeds) + 1
    if not blk.contains("mining", low, high):
        a, b = blk.mining
        raise ValueError(f"--base-seeds {low}:{high} lie outside the {name} block's mining bases {a}:{b}")


def git_state(root: str | Path = ".", log: str | Path = TEST_LOG) -> dict[str, Any]:
    """``{"commit": HEAD's sha or None, "dirty": whether a tracked file differs from it, or None}``.

    The test log ``log`` itself is left out (each logged run appends to it) and so are untracked files (the
    results a run just wrote): "dirty" says whether the code and configs that ran differ from the commit."""
    def git(*args: str) -> str | None:
        try:
            return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, check=True,
                                  timeout=30).stdout
        except (OSError, subprocess.SubprocessError):
            return None  # not a git checkout (an installed package): recorded as unknown
    commit = git("rev-parse", "HEAD")
    status = git("status", "--porcelain", "--untracked-files=no", "--", ".", f":!{log}")
    return {"commit": commit.strip() if commit else None, "dirty": bool(status.strip()) if status is not None
            else None}


def log_entry(command: str, policies: Sequence[dict[str, Any]], suites: Sequence[str],
                   difficulty: float | None, episodes_per_scenario: int | None, output: str | Path,
                   seeds: Sequence[int], root: str | Path = ".", state: dict[str, Any] | None = None
              ) -> dict[str, Any]:
    """One test-log line: who was tested (``policies``: per policy ``{"spec": the command-line word, "name": its
    row, "weights_sha256": of its weights, None for a rule}``), when (UTC, ISO 8601), on which commit (and
    whether the tree was dirty), what was played (command, suites, difficulty, episodes per scenario, the seed
    range [low, high)) and where the result went. ``state``: :func:`git_state` taken when the run started (the
    code that ran; the tree may have moved on by the end), else read now."""
    return {"utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            **(state if state is not None else git_state(root)), "command": command, "policies": [dict(p) for p in policies],
            "suites": list(suites), "difficulty": difficulty, "episodes_per_scenario": episodes_per_scenario,
            "seeds": [int(min(seeds)), int(max(seeds)) + 1], "output": str(output)}


def append_test_log(path: str | Path, entry: dict[str, Any]) -> Path:
    """Append ``entry`` as one JSON line to ``path`` (created with its folder if missing)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a") as f:
        f.write(json.dumps(entry, sort_keys=True, allow_nan=False) + "\n")
    return path
