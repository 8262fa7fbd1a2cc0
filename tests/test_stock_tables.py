"""docs/stock_envs.md's tables are the ones experiments/stock_envs/tables.py makes from the committed outputs."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_stock_tables_in_the_docs_are_current():
    spec = importlib.util.spec_from_file_location("stock_tables", ROOT / "experiments" / "stock_envs" / "tables.py")
    tables = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tables)
    text = tables.render()
    assert "### highway-v0" in text and "sb3-dqn-20000" in text, "the committed outputs are gone"
    doc = (ROOT / "docs" / "stock_envs.md").read_text()
    assert f"{tables.START}\n\n{tables.doc_section(text)}\n{tables.END}" in doc, \
        "docs/stock_envs.md is stale: run .venv/bin/python experiments/stock_envs/tables.py --write and commit it"


def test_fisher_exact_matches_known_values():
    spec = importlib.util.spec_from_file_location("stock_tables", ROOT / "experiments" / "stock_envs" / "tables.py")
    tables = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tables)
    assert abs(tables.fisher_exact_p(1, 10, 9, 10) - 0.0010934) < 1e-6  # R: fisher.test(matrix(c(1,9,9,1),2))
    assert tables.fisher_exact_p(5, 10, 5, 10) == 1.0
