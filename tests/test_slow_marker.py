"""The `slow` marker of tests/conftest.py names only files and tests that exist (a rename must not silently move a
slow test into `make test-fast`)."""

import ast
from pathlib import Path

from conftest import SLOW_FILES, SLOW_TESTS

TESTS = Path(__file__).resolve().parent


def test_slow_entries_name_existing_tests():
    assert all((TESTS / name).is_file() for name in SLOW_FILES), sorted(n for n in SLOW_FILES
                                                                        if not (TESTS / n).is_file())
    for entry in SLOW_TESTS:
        file, _, function = entry.partition("::")
        tree = ast.parse((TESTS / file).read_text())
        assert function in {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}, entry
