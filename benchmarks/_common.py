"""Shared by the benchmark scripts (not a benchmark): repository paths.

Every script in ``benchmarks/`` runs from a fresh clone after ``pip install -e .`` (what ``make test`` does),
from any working directory: relative shipped paths (``configs/``, ``pretrained/``) are looked up in the working
directory first, then in this repository.
"""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def repo_path(path: str | Path) -> str:
    """``path`` when absolute or present under the working directory, else the same path in :data:`REPO`."""
    path = Path(path)
    if path.is_absolute() or path.exists() or not (REPO / path).exists():
        return str(path)
    return str(REPO / path)
