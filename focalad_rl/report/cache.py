"""The evaluation cache: results keyed by exactly what they are a function of.

An open-loop result is a function of the weights, the architecture, the dataset and the split; a closed-loop
result of the policy and the protocol (suites, episodes, seeds, difficulty, duration). Each is stored as one
JSON file ``<root>/<kind>/<key>.json`` holding ``{"parts": <what the key hashes>, "value": <the result>}``,
where the key is the sha256 of the canonical JSON of the parts. Fingerprints:

* a FocalAD checkpoint: sha256 of ``model.safetensors`` plus the ``model`` section of ``config.json``
  (``top_k`` and the ELAI switches change behaviour without changing any weight shape);
* a dataset: sha256 of ``manifest.json``, which lists the sha256 of every shard file;
* a reference policy (expert, constant velocity): its name and the package version, so a new release
  re-evaluates them.

Code changes inside a release are not seen: pass ``--no-cache`` (or delete the cache directory) after editing
the simulator or the metrics.
"""

from __future__ import annotations

import hashlib
import json
from collections import Counter
from pathlib import Path
from typing import Any

from focalad_rl.checkpoint import WEIGHTS, read_checkpoint_info
from focalad_rl.data.shards import MANIFEST
from focalad_rl.runs import write_json_atomic

CACHE_VERSION = 2  # bump when the layout of a cached value changes (2: failure / off-road rates and flags)
_CHUNK = 1 << 20


def file_sha256(path: str | Path) -> str:
    """Hex sha256 of a file's bytes, read in 1 MiB chunks."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(_CHUNK), b""):
            digest.update(chunk)
    return digest.hexdigest()


def checkpoint_fingerprint(checkpoint: str | Path) -> dict[str, str]:
    """``{"weights_sha256", "architecture_sha256"}`` of a FocalAD checkpoint directory."""
    info = read_checkpoint_info(checkpoint)
    return {"weights_sha256": file_sha256(Path(checkpoint) / WEIGHTS),
            "architecture_sha256": canonical_sha256(info["model"])}


def dataset_fingerprint(root: str | Path) -> str:
    """Hex sha256 of the dataset's ``manifest.json`` (it lists every shard file's sha256)."""
    return file_sha256(Path(root) / MANIFEST)


def canonical_sha256(value: Any) -> str:
    """sha256 of ``value`` as JSON with sorted keys and no whitespace (equal dicts hash the same)."""
    text = json.dumps(value, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


class EvaluationCache:
    """Cached evaluation results under ``root``; ``enabled=False``: every lookup misses, nothing is stored.

    ``hits`` and ``misses`` count lookups per kind ("open_loop", "closed_loop"), so a caller (and a test) can
    tell whether anything was re-evaluated.
    """

    def __init__(self, root: str | Path, enabled: bool = True):
        self.root = Path(root)
        self.enabled = enabled
        self.hits: Counter[str] = Counter()
        self.misses: Counter[str] = Counter()

    def path(self, kind: str, parts: dict[str, Any]) -> Path:
        return self.root / kind / f"{canonical_sha256({'cache_version': CACHE_VERSION, **parts})}.json"

    def load(self, kind: str, parts: dict[str, Any]) -> Any | None:
        """The stored value for ``parts``, or ``None`` (a miss) when absent, unreadable or stale."""
        path = self.path(kind, parts)
        if self.enabled and path.is_file():
            try:
                entry = json.loads(path.read_text())
            except (OSError, json.JSONDecodeError):
                entry = None  # a damaged entry is re-evaluated and overwritten, never trusted
            # the stored parts must match, not only their hash: guards against a hand-edited or truncated file
            if isinstance(entry, dict) and entry.get("parts") == json.loads(json.dumps(parts, default=str)):
                self.hits[kind] += 1
                return entry["value"]
        self.misses[kind] += 1
        return None

    def store(self, kind: str, parts: dict[str, Any], value: Any) -> Path | None:
        """Write ``value`` for ``parts`` atomically; nothing when the cache is disabled."""
        if not self.enabled:
            return None
        return write_json_atomic(self.path(kind, parts), {"parts": parts, "value": value})

    def summary(self) -> dict[str, Any]:
        """``{"enabled", "root", "hits": {kind: n}, "misses": {kind: n}}`` for metrics.json."""
        return {"enabled": self.enabled, "root": str(self.root), "hits": dict(self.hits),
                "misses": dict(self.misses)}
