"""Shared by the benchmark scripts (not a benchmark): repository paths and the small expert dataset some need.

Every script in ``benchmarks/`` runs from a fresh clone after ``pip install -e .`` (what ``make test`` does),
from any working directory: relative shipped paths (``configs/``, ``pretrained/``) are looked up in the working
directory first, then in this repository; a script that needs expert data takes ``--data DIR`` or collects a
small dataset into its scratch directory and says so in one line on stderr.
"""

from __future__ import annotations

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: the small dataset collected when no --data is given: enough imitation batches for a timed PPO run
SMALL_EPISODES = 4
SMALL_EPISODE_S = 8.0


def repo_path(path: str | Path) -> str:
    """``path`` when absolute or present under the working directory, else the same path in :data:`REPO`."""
    path = Path(path)
    if path.is_absolute() or path.exists() or not (REPO / path).exists():
        return str(path)
    return str(REPO / path)


def expert_data(data: str | None, scratch: Path, script: str, split: str = "nominal-train") -> str:
    """The dataset root to take imitation batches from.

    ``data`` (``--data``) is opened and checked (one line and exit 2 when it is not a dataset with ``split``);
    without it, :data:`SMALL_EPISODES` expert episodes of :data:`SMALL_EPISODE_S` s are collected into
    ``scratch/data`` (a few seconds), with one line on stderr saying so.
    """
    from focalad_rl.data.collect import collect
    from focalad_rl.data.config import CollectConfig
    from focalad_rl.data.dataset import open_split

    if data is not None:
        try:
            open_split(data, split, verify=False)
        except ValueError as err:  # DatasetError: one line naming the file
            raise SystemExit(f"{script}: --data {data}: {err}") from None
        return data
    root = scratch / "data"
    print(f"{script}: no --data given; collecting {SMALL_EPISODES} expert episodes into {root} for the "
          "imitation term (pass --data DIR to use an existing dataset)", file=sys.stderr, flush=True)
    config = CollectConfig(episode_duration=SMALL_EPISODE_S, workers=1, progress=False)
    config.nominal_train.episodes = SMALL_EPISODES
    config.nominal_val.episodes = 0
    config.adversarial_val.episodes = 0
    collect(config, root)
    return str(root)
