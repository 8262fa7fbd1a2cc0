"""Shared test settings and helpers (tests/ is on sys.path: ``from conftest import TINY, Payload``)."""

from pathlib import Path

import pytest
import torch

from focalad_rl.model import ModelConfig

#: The tiny FocalAD every test builds (hidden 16, 2 heads, one encoder and one decoder layer): seconds, not
#: minutes, on 2 cores. A test that needs a variant derives it: ``dataclasses.replace(TINY, use_elai=False)``.
TINY = ModelConfig(hidden_dim=16, heads=2, encoder_layers=1, decoder_layers=1)


class Payload:
    """A pickle that creates ``marker`` when unpickled: proof that a loader ran code from the file."""

    def __init__(self, marker: str | Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """Tiny tensors: one intra-op thread is fastest and immune to OpenMP spinning on a shared 2-core box."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


#: Tests slower than ~2 s on the shared 2-core machine (whole files where a module fixture is the cost) are
#: marked `slow`, so `make test-fast` (pytest -m "not slow") stays under a minute; `make test` runs them all.
#: A new slow test goes here or carries @pytest.mark.slow itself (tests/test_slow_marker.py checks the names).
SLOW_FILES = frozenset({
    "test_adversary_pool.py", "test_collectors.py", "test_dagger.py", "test_demo.py", "test_distributed.py",
    "test_fast_sim_random.py", "test_fast_sim_suite.py", "test_finetune.py", "test_hardening_benchmarks.py",
    "test_hardening_demo.py", "test_mining.py", "test_mining_attackers.py", "test_pretrain_pipeline.py",
    "test_reliability.py", "test_report.py",
})
SLOW_TESTS = frozenset({
    "test_bench.py::test_options_after_the_name_reach_the_script",
    "test_cli.py::test_subpackages_are_mapped_not_top_level",
    "test_closed_loop_eval.py::test_workers_give_the_same_records_as_one_process",
    "test_envs_torchrl.py::test_check_env_specs_parallel_spawn",
    "test_fast_sim.py::test_whole_episodes_are_bit_identical",
    "test_hardening_docs.py::test_docs_parallel_env_snippet_runs_as_a_script",
    "test_reference_planners.py::test_lookahead_expert_survives_what_constant_velocity_crashes_into",
    "test_reference_planners.py::test_reference_rows_by_name_in_the_evaluator",
    "test_search_expert.py::test_search_expert_survives_what_constant_velocity_crashes_into",
    "test_search_expert.py::test_the_evaluator_drives_it_by_name_with_the_env",
})


def pytest_collection_modifyitems(config, items):
    for item in items:
        file = item.nodeid.split("::")[0].rpartition("/")[2]
        if file in SLOW_FILES or f"{file}::{item.originalname}" in SLOW_TESTS:
            item.add_marker(pytest.mark.slow)
