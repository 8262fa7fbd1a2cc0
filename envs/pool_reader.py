"""An adversary pool the mixture env draws episodes from: mined (scenario, seed, adversary parameters) entries.

The pool file is JSON (never a pickle), written atomically by whoever mines against the policy being trained
(``algos/adversary_pool.py``)::

    {"format": "focalad-adversary-pool", "version": 1, "refresh": k,
     "entries": [{"scenario": "cut-in", "seed": 700012, "adversary": {"time_gap": 0.41, ...}}, ...]}

:class:`PoolReader` re-reads it when its modification time or size changes (checked at every reset: one
``stat``), so a refresh reaches every env copy, in this process or in collector workers, without a message.
A pool episode replays the entry exactly: the env resets with the entry's seed and parameters, as
``focalad/<scenario>-v0`` would (see ``AdversarialMixtureEnv``). An absent file is an empty pool (the first
refresh has not happened yet); a malformed one raises a one-line ``ValueError`` naming file, key and value.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

from focalad_rl.envs.registry import PARAMS

FORMAT = "focalad-adversary-pool"
VERSION = 1


def check_pool(data, path: str) -> list[dict]:
    """The entries of a pool file's content ``data``; one-line ``ValueError`` naming ``path`` and the key."""
    if not isinstance(data, dict) or data.get("format") != FORMAT or data.get("version") != VERSION:
        raise ValueError(f"{path}: not an adversary pool (expected format '{FORMAT}', version {VERSION})")
    entries = data.get("entries")
    if not isinstance(entries, list):
        raise ValueError(f"{path}: 'entries' = {json.dumps(entries)[:60]} must be a list")  # noqa: TRY004
    out = []
    for i, entry in enumerate(entries):
        key = f"{path}: 'entries[{i}]"
        scenario = entry.get("scenario") if isinstance(entry, dict) else None
        if scenario not in PARAMS:
            raise ValueError(f"{key}.scenario' = {json.dumps(scenario)} must be one of {', '.join(PARAMS)}")
        seed = entry.get("seed")
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**32:
            raise ValueError(f"{key}.seed' = {json.dumps(seed)} must be an integer in [0, {2**32 - 1}]")
        adversary = entry.get("adversary")
        if not isinstance(adversary, dict) or set(adversary) != set(PARAMS[scenario]):
            raise ValueError(f"{key}.adversary' must give exactly {', '.join(PARAMS[scenario])}")
        for name, value in adversary.items():
            low, high = PARAMS[scenario][name].bounds
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or not low <= value <= high:
                raise ValueError(f"{key}.adversary.{name}' = {json.dumps(value)} is out of range [{low}, {high}]")
        out.append({"scenario": scenario, "seed": seed, "adversary": {k: float(v) for k, v in adversary.items()}})
    return out


class PoolReader:
    """The entries of one pool file, re-read when the file changes."""

    def __init__(self, path: str):
        self.path = str(path)
        self._stamp: tuple | None = None
        self.entries: list[dict] = []

    def current(self) -> list[dict]:
        try:
            stat = os.stat(self.path)
        except FileNotFoundError:
            self._stamp, self.entries = None, []
            return self.entries
        stamp = (stat.st_mtime_ns, stat.st_size, stat.st_ino)
        if stamp != self._stamp:
            try:
                data = json.loads(Path(self.path).read_text(encoding="utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError) as err:
                raise ValueError(f"{self.path}: not a JSON adversary pool ({str(err).splitlines()[0]})") from None
            self.entries, self._stamp = check_pool(data, self.path), stamp
        return self.entries
