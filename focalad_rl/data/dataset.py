"""Reading a collected dataset: manifest checks, memory-mapped shards, and shuffled minibatches.

Loading never unpickles: the manifest is JSON, each shard's ``meta.json`` is JSON and must name only plain
TensorDicts, and ``TensorDict.load_memmap(..., allow_pickle=False)`` maps the raw ``.memmap`` files read-only
(copy-on-write, so an in-place op in training never reaches the files). Every problem raises one
:class:`DatasetError` naming the file and what is wrong::

    from focalad_rl.data import load_split, minibatches
    train = load_split("runs/collect/expert", "nominal-train")      # TensorDict, batch [num_samples]
    for batch in minibatches(train, 256, seed=0):                    # contract TensorDicts, batch [256]
        ...
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import torch
from tensordict import TensorDict

from focalad_rl.data.shards import (
    FORMAT,
    FORMAT_VERSION,
    MANIFEST,
    TENSORDICT_TYPE,
    DatasetError,
    sha256_file,
)
from focalad_rl.scene import SceneError, validate_scene

__all__ = ["DatasetError", "ShardedSplit", "load_manifest", "load_split", "minibatches", "open_split"]


def load_manifest(root: str | Path) -> dict:
    """Read and check ``root/manifest.json`` (format and version); return it as a dict."""
    path = Path(root) / MANIFEST
    if not path.is_file():
        raise DatasetError(f"{path}: no manifest (not a dataset, or its collection did not finish)")
    try:
        manifest = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise DatasetError(f"{path}: not valid JSON ({err})") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        found = manifest.get("format") if isinstance(manifest, dict) else type(manifest).__name__
        raise DatasetError(f"{path}: format is {found!r}, expected {FORMAT!r}")
    if manifest.get("format_version") != FORMAT_VERSION:
        raise DatasetError(f"{path}: format_version is {manifest.get('format_version')!r}, this reader reads "
                           f"version {FORMAT_VERSION}; re-collect the dataset")
    if not isinstance(manifest.get("splits"), dict):
        raise DatasetError(f"{path}: field 'splits' is missing or not a mapping")
    return manifest


def _split_entry(root: Path, manifest: dict, split: str) -> dict:
    path = root / MANIFEST
    splits = manifest["splits"]
    if split not in splits:
        raise DatasetError(f"{path}: no split '{split}' (splits: {', '.join(splits) or 'none'})")
    entry = splits[split]
    if not entry.get("shards") or not entry.get("num_samples"):
        raise DatasetError(f"{path}: split '{split}' is empty (0 samples; {entry.get('num_episodes', 0)} "
                           "episodes kept)")
    return entry


def _load_shard(root: Path, shard: dict, verify: bool) -> TensorDict:
    shard_dir = root / shard["path"]
    if not shard_dir.is_dir():
        raise DatasetError(f"{shard_dir}: shard listed in the manifest is missing")
    expected = shard["files"]
    found = {p.relative_to(shard_dir).as_posix() for p in shard_dir.rglob("*") if p.is_file()}
    for name in sorted(set(expected) - found):
        raise DatasetError(f"{shard_dir / name}: file listed in the manifest is missing")
    for name in sorted(found - set(expected)):
        raise DatasetError(f"{shard_dir / name}: file not listed in the manifest")
    if verify:
        for name, digest in expected.items():
            if sha256_file(shard_dir / name) != digest:
                raise DatasetError(f"{shard_dir / name}: sha256 does not match the manifest (file corrupted "
                                   "or changed)")
    for name in expected:
        if name.endswith("meta.json"):
            _check_meta(shard_dir / name)
    try:
        td = TensorDict.load_memmap(shard_dir, allow_pickle=False, mode="r")
    except (RuntimeError, ValueError, OSError, KeyError) as err:
        raise DatasetError(f"{shard_dir}: cannot be memory-mapped ({err})") from None
    if not isinstance(td, TensorDict) or tuple(td.batch_size) != (shard["num_samples"],):
        raise DatasetError(f"{shard_dir}: holds batch {list(getattr(td, 'batch_size', []))}, manifest says "
                           f"[{shard['num_samples']}]")
    try:
        validate_scene(td, require_data=True, where=str(shard_dir))
    except SceneError as err:
        raise DatasetError(str(err)) from None
    return td


def _check_meta(path: Path) -> None:
    """A shard's meta.json must be JSON naming plain TensorDicts and tensors of the sizes on disk."""
    try:
        meta = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise DatasetError(f"{path}: not valid JSON ({err})") from None
    if meta.get("_type") != TENSORDICT_TYPE:
        raise DatasetError(f"{path}: names type {meta.get('_type')!r}, expected a plain TensorDict")
    for key, entry in meta.items():
        if not isinstance(entry, dict) or "dtype" not in entry:
            continue
        file = path.parent / f"{key}.memmap"
        dtype = getattr(torch, str(entry["dtype"]).removeprefix("torch."), None)
        if not isinstance(dtype, torch.dtype) or entry.get("is_nested"):
            raise DatasetError(f"{path}: key '{key}' has an unsupported dtype/layout {entry['dtype']!r}")
        size = torch.Size(entry["shape"]).numel() * torch.empty((), dtype=dtype).element_size()
        actual = file.stat().st_size if file.is_file() else 0
        if size and actual != size:
            raise DatasetError(f"{file}: {actual} bytes, expected {size} for shape {entry['shape']} "
                               f"{entry['dtype']} (truncated or corrupted)")


class ShardedSplit:
    """A split as its memory-mapped shards, indexable without copying the whole split into memory.

    ``len(split)`` is the number of samples; ``split[index]`` with a [B] int64 tensor (global sample indices)
    gathers a TensorDict batch [B] in that order.
    """

    def __init__(self, shards: list[TensorDict], name: str = "") -> None:
        self.shards, self.name = shards, name
        sizes = torch.tensor([int(s.batch_size[0]) for s in shards], dtype=torch.int64)
        self.starts = torch.cumsum(sizes, 0) - sizes
        self._len = int(sizes.sum())

    def __len__(self) -> int:
        return self._len

    def __getitem__(self, index: torch.Tensor) -> TensorDict:
        index = torch.as_tensor(index, dtype=torch.int64).reshape(-1)
        if index.numel() and (int(index.min()) < 0 or int(index.max()) >= self._len):
            raise IndexError(f"sample index out of range [0, {self._len})")
        shard = torch.searchsorted(self.starts, index, right=True) - 1
        parts, order = [], []
        for s in torch.unique(shard).tolist():
            where = (shard == s).nonzero().squeeze(-1)
            parts.append(self.shards[s][index[where] - self.starts[s]])
            order.append(where)
        batch = torch.cat(parts, dim=0)
        return batch[torch.argsort(torch.cat(order))]

    def to_tensordict(self) -> TensorDict:
        """The whole split as one TensorDict (the memmap itself when there is one shard, else a copy)."""
        return self.shards[0] if len(self.shards) == 1 else torch.cat(self.shards, dim=0)


def open_split(root: str | Path, split: str, *, verify: bool = True) -> ShardedSplit:
    """Check the manifest and every shard of ``split`` and map them (see :class:`ShardedSplit`).

    Args:
        root: the dataset directory (holding ``manifest.json``).
        split: ``nominal-train``, ``nominal-val``, ``adversarial-val``, or any split the manifest lists.
        verify: check every file's sha256 against the manifest (reads each file once); ``False`` is the fast
            path that still checks file lists, sizes, keys, shapes and finiteness.
    """
    root = Path(root)
    manifest = load_manifest(root)
    entry = _split_entry(root, manifest, split)
    shards = [_load_shard(root, shard, verify) for shard in entry["shards"]]
    total = sum(int(s.batch_size[0]) for s in shards)
    if total != entry["num_samples"]:
        raise DatasetError(f"{root / MANIFEST}: split '{split}' lists {entry['num_samples']} samples, its "
                           f"shards hold {total}")
    return ShardedSplit(shards, split)


def load_split(root: str | Path, split: str, *, verify: bool = True) -> TensorDict:
    """``split`` as one contract TensorDict, batch [num_samples] (memory-mapped when it is a single shard,
    concatenated into memory otherwise; use :func:`open_split` to keep many shards mapped)."""
    return open_split(root, split, verify=verify).to_tensordict()


def minibatches(data: TensorDict | ShardedSplit, batch_size: int, *, seed: int = 0, drop_last: bool = False,
                generator: torch.Generator | None = None) -> Iterator[TensorDict]:
    """One epoch of shuffled minibatches (contract TensorDicts, batch [batch_size]; the last may be smaller).

    The order is a pure function of ``seed`` (or of ``generator``'s state when one is given, so successive
    epochs can draw successive permutations from one generator).
    """
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    if generator is None:
        generator = torch.Generator().manual_seed(seed)
    count = len(data) if isinstance(data, ShardedSplit) else int(data.batch_size[0])
    order = torch.randperm(count, generator=generator)
    stop = count - count % batch_size if drop_last else count
    for start in range(0, stop, batch_size):
        yield data[order[start:start + batch_size]]
