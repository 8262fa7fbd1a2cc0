"""docs/config.md is generated from the schemas (scripts/config_reference.py): it must be current."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_docs_config_md_is_current():
    spec = importlib.util.spec_from_file_location("config_reference", ROOT / "scripts" / "config_reference.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    assert script.OUT == ROOT / "docs" / "config.md"
    assert script.OUT.read_text() == script.render(), \
        "docs/config.md is stale: run .venv/bin/python scripts/config_reference.py and commit it"
