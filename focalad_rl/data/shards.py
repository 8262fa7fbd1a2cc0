"""Dataset storage: memory-mapped TensorDict shards plus one ``manifest.json``.

Layout of a dataset root::

    manifest.json                     written last, atomically: no manifest = no (finished) dataset
    nominal-train/shard-00000/        TensorDict.memmap_ output: meta.json + <key>.memmap per tensor
    nominal-train/shard-00001/
    nominal-val/shard-00000/
    adversarial-val/shard-00000/

Each shard holds whole episodes of one split (batch [num_samples], the scene contract with data keys). It is
written under ``<split>/.tmp-shard-XXXXX-<pid>/`` and renamed into place, so an interrupted run never leaves a
half shard under a real name; readers only open shards the manifest lists, and :func:`remove_stale_temp` clears
leftovers. The manifest records, per shard, the sha256 of every file, so corruption is found by name.

Manifest fields: ``format`` (``"focalad-rl/dataset"``), ``format_version``, ``created`` (UTC ISO time),
``config`` (the CollectConfig), ``env_config`` (what every episode ran with, less per-split difficulty),
``criticality`` (the label's constants), ``keys`` (key → shape per sample and dtype), ``splits``: name →
``{num_samples, num_episodes (kept), seeds (all rolled out), scenarios, survived_only, episodes: [{episode,
seed, scenario, survived, crashed, kept, num_samples, collisions, adversary_id, adversary_params, ...}],
shards: [{path, num_samples, episodes, files: {relative file: sha256}}]}``.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import time
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from focalad_rl import scene as S
from focalad_rl.config import InputError
from focalad_rl.runs import write_json_atomic

FORMAT = "focalad-rl/dataset"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"
TEMP_PREFIX = ".tmp-"
TENSORDICT_TYPE = "<class 'tensordict._td.TensorDict'>"  # the only class a shard's meta.json may name


class DatasetError(InputError):
    """A dataset that cannot be read as written; the message names the file and what is wrong."""


def shard_name(index: int) -> str:
    return f"shard-{index:05d}"


def sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def shard_files(shard_dir: Path) -> dict[str, str]:
    """``{path relative to the shard dir: sha256}`` for every file under it, sorted."""
    return {p.relative_to(shard_dir).as_posix(): sha256_file(p)
            for p in sorted(shard_dir.rglob("*")) if p.is_file()}


def samples_to_tensordict(samples: dict[str, np.ndarray]) -> TensorDict:
    """A flat dict of numpy arrays (``meta/<key>`` for meta) → the contract TensorDict, batch [K]."""
    count = int(samples["critical"].shape[0])
    data = {key: torch.from_numpy(np.ascontiguousarray(samples[key])) for key in S.SCENE_FIELDS}
    meta = TensorDict({key: torch.from_numpy(np.ascontiguousarray(samples[f"meta/{key}"]))
                       for key in S.META_KEYS}, batch_size=[count])
    return TensorDict({**data, "meta": meta}, batch_size=[count])


def key_schema() -> dict[str, dict]:
    """Per-sample shape and dtype of every stored key (``meta.<key>`` for meta), for the manifest."""
    out = {key: {"shape": list(f.shape), "dtype": "bool" if f.kind == "bool" else "float32"}
           for key, f in S.SCENE_FIELDS.items()}
    out.update({f"meta.{key}": {"shape": [], "dtype": "int64"} for key in S.META_KEYS})
    return out


def write_shard(root: Path, split: str, index: int, td: TensorDict) -> dict:
    """Write ``td`` as shard ``index`` of ``split`` (temp dir, then rename); return its manifest entry."""
    final = root / split / shard_name(index)
    if final.exists():
        raise DatasetError(f"{final}: shard already exists; collect into a new directory")
    temp = root / split / f"{TEMP_PREFIX}{shard_name(index)}-{os.getpid()}"
    if temp.exists():
        shutil.rmtree(temp)
    temp.parent.mkdir(parents=True, exist_ok=True)
    td.memmap_(temp)
    files = shard_files(temp)
    for name in files:  # flush file contents before the rename makes the shard visible
        with open(temp / name, "rb") as fh:
            os.fsync(fh.fileno())
    os.replace(temp, final)
    return {"path": f"{split}/{shard_name(index)}", "num_samples": int(td.batch_size[0]), "files": files}


def remove_stale_temp(root: Path) -> list[Path]:
    """Delete half-written shard dirs (``<split>/.tmp-*``) an interrupted run left; return what was removed."""
    removed = []
    if root.is_dir():
        for split_dir in root.iterdir():
            if split_dir.is_dir():
                for temp in split_dir.glob(f"{TEMP_PREFIX}*"):
                    shutil.rmtree(temp, ignore_errors=True)
                    removed.append(temp)
    return removed


class ShardWriter:
    """Buffers the samples of one split and writes a shard each time ``shard_size`` samples have gathered.

    Shards close at episode boundaries, so an episode never straddles two shards.
    """

    def __init__(self, root: Path, split: str, shard_size: int) -> None:
        self.root, self.split, self.shard_size = Path(root), split, shard_size
        self.shards: list[dict] = []
        self._pending: list[TensorDict] = []
        self._episodes: list[int] = []

    @property
    def pending(self) -> int:
        return sum(int(td.batch_size[0]) for td in self._pending)

    def add_episode(self, episode: int, samples: dict[str, np.ndarray]) -> None:
        td = samples_to_tensordict(samples)
        if td.batch_size[0] == 0:
            return
        self._pending.append(td)
        self._episodes.append(episode)
        if self.pending >= self.shard_size:
            self.flush()

    def flush(self) -> None:
        if not self._pending:
            return
        td = torch.cat(self._pending, dim=0)
        entry = write_shard(self.root, self.split, len(self.shards), td)
        entry["episodes"] = list(self._episodes)
        self.shards.append(entry)
        self._pending, self._episodes = [], []


def write_manifest(root: Path, *, config: dict, env_config: dict, criticality: dict, splits: dict) -> Path:
    """Write ``manifest.json`` atomically (the last file of a collection)."""
    manifest = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "config": config,
        "env_config": env_config,
        "criticality": criticality,
        "keys": key_schema(),
        "splits": splits,
    }
    return write_json_atomic(Path(root) / MANIFEST, manifest)
