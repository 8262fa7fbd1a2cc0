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
    "test_hardening_demo.py", "test_hardening_pickle.py", "test_mining.py", "test_mining_attackers.py",
    "test_pretrain_pipeline.py", "test_reliability.py", "test_report.py", "test_tracking.py",
})
SLOW_TESTS = frozenset({
    "test_attention.py::test_command_runs_end_to_end_on_one_episode_per_scenario",
    "test_attention.py::test_the_rear_car_is_the_nearest_behind_in_the_target_lane",
    "test_bench.py::test_options_after_the_name_reach_the_script",
    "test_cli.py::test_subpackages_are_mapped_not_top_level",
    "test_closed_loop_eval.py::test_workers_give_the_same_records_as_one_process",
    "test_env_section.py::test_collect_env_reaches_the_expert_episodes_in_worker_processes",
    "test_env_section.py::test_evaluate_env_reaches_the_closed_loop_envs_in_worker_processes",
    "test_envs_torchrl.py::test_check_env_specs_parallel_spawn",
    "test_fast_sim.py::test_neighbours_match_stock_on_random_multi_segment_scenes",
    "test_fast_sim.py::test_separating_axis_prefilter_only_skips_pairs_the_stock_test_ignores",
    "test_fast_sim.py::test_spawned_dropped_and_moved_vehicles_are_tracked",
    "test_fast_sim.py::test_whole_episodes_are_bit_identical",
    "test_hardening_docs.py::test_docs_parallel_env_snippet_runs_as_a_script",
    "test_hardening_runs.py::test_finished_pretrain_is_kept_by_resume_and_refused_without_overwrite",
    "test_losses.py::test_few_adam_steps_reduce_the_loss_on_a_fixed_batch",
    "test_ppo.py::test_the_executed_acceleration_changes_the_simulator",
    "test_ppo.py::test_the_lane_safety_mask_keeps_the_ratio_exact_through_a_real_collection_and_update",
    "test_ppo_update.py::test_the_anchor_pulls_the_head_back_to_the_prior_on_its_states",
    "test_ppo_update.py::test_the_critic_learns_a_function_of_the_cached_features",
    "test_reference_planners.py::test_idm_planner_brakes_behind_a_braking_leader_and_keeps_its_lane",
    "test_reference_planners.py::test_lookahead_expert_survives_what_constant_velocity_crashes_into",
    "test_reference_planners.py::test_reference_rows_by_name_in_the_evaluator",
    "test_render.py::test_gif_of_a_scenario_shows_ego_and_adversary",
    "test_report_env_section.py::test_report_env_reaches_a_mined_files_replay",
    "test_report_env_section.py::test_report_env_reaches_the_closed_loop_and_the_replays_and_keys_the_cache",
    "test_report_render.py::test_all_zero_increase_rate_panel_is_not_drawn",
    "test_sb3_baseline.py::test_discrete_variant_through_the_command",
    "test_sb3_baseline.py::test_trajectory_variant_trains_saves_loads_and_is_scored",
    "test_search_expert.py::test_search_expert_survives_what_constant_velocity_crashes_into",
    "test_search_expert.py::test_searching_leaves_the_real_episode_as_a_replay_of_its_actions",
    "test_search_expert.py::test_the_evaluator_drives_it_by_name_with_the_env",
    "test_trainable_parts.py::test_a_trained_network_saved_and_reloaded_acts_identically",
    "test_trainable_parts.py::test_the_imitation_term_acts_only_with_a_weight_and_only_on_the_backbone",
})


def pytest_collection_modifyitems(config, items):
    for item in items:
        file = item.nodeid.split("::")[0].rpartition("/")[2]
        if file in SLOW_FILES or f"{file}::{item.originalname}" in SLOW_TESTS:
            item.add_marker(pytest.mark.slow)
