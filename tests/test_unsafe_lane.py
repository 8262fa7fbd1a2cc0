"""The unsafe-lane term (``ppo.unsafe_lane_coeff``): the lane-safety rule on the scene's true gaps as a training
target for a scene-only lane choice. Where the batch's gaps say a side lane is unsafe, the update takes probability
off that lane, and the safe one gains; where no lane is unsafe it has no gradient; at weight 0 it is absent; nothing of it
is read or executed."""

from __future__ import annotations

import pytest
import torch
from test_trainable_parts import actor, collect, one_step_ppo, update_inputs

from focalad_rl.algos.ppo_config import PPOConfig
from focalad_rl.algos.ppo_update import ppo_update
from focalad_rl.config import ConfigError
from focalad_rl.lane_relation import MAX_GAP
from focalad_rl.model.head_spec import HeadSpec
from focalad_rl.model.refinement import GAP_KEY, LANE_KEY, lane_probabilities, safe_lanes, unsafe_lanes

LEFT, RIGHT = 1, 2


@pytest.fixture(scope="module")
def collected():
    return collect(actor(("head",)))


def gaps_with(batch, unsafe_left: bool) -> torch.Tensor:
    """[N, 12] every lane clear (the farthest gap, nothing closing), or the left lane's rear car touching the ego."""
    gaps = torch.zeros_like(batch[GAP_KEY])
    gaps[..., 0::2] = MAX_GAP
    if unsafe_left:
        gaps[..., 4 + 2] = 0.0  # left lane (index 1), rear (side 1), gap: slot 1·4 + 1·2 + 0
    return gaps


def with_lanes(batch, unsafe_left: bool):
    batch = batch.clone()
    batch[LANE_KEY] = torch.ones_like(batch[LANE_KEY])  # both side lanes exist
    batch[GAP_KEY] = gaps_with(batch, unsafe_left)
    return batch


def test_the_rule_reads_the_gaps_as_the_mask_does():
    clear = torch.zeros(12)
    clear[0::2] = MAX_GAP
    blocked = clear.clone()
    blocked[4 + 2] = 0.0
    assert safe_lanes(clear).tolist() == [True, True, True] and safe_lanes(blocked).tolist() == [True, False, True]
    lanes = torch.tensor([True, True, False])  # no right lane on the map
    assert unsafe_lanes(lanes, blocked).tolist() == [False, True, False]
    assert unsafe_lanes(lanes, clear).tolist() == [False, False, False]


def lane_mass(ac, batch):
    with torch.no_grad():
        return lane_probabilities(ac.distribution(batch))


def test_the_term_takes_probability_off_the_unsafe_lane_only(collected):
    batch = with_lanes(collected[0], unsafe_left=True)
    for coeff in (0.0, 1.0):
        ac = actor(("head",))
        before = lane_mass(ac, batch)
        assert float(before[..., LEFT].mean()) > 0.05  # the fresh head offers the change
        inputs, _ = update_inputs(ac, batch, one_step_ppo(unsafe_lane_coeff=coeff, head=HeadSpec(lane_change=True)),
                                  lr=1e-2)
        inputs.batch["advantage"] = torch.zeros_like(inputs.batch["advantage"])  # no reward signal: the term alone
        stats = [ppo_update(inputs) for _ in range(10)]
        after = lane_mass(ac, batch)
        if coeff:
            assert stats[0]["grad_norm_unsafe_lane"] > 0
            assert stats[-1]["unsafe_lane_mass"] < 0.5 * stats[0]["unsafe_lane_mass"]
            assert float(after[..., LEFT].mean()) < 0.5 * float(before[..., LEFT].mean())
            assert float(after[..., RIGHT].mean()) > float(before[..., RIGHT].mean())  # the safe lane gains
        else:  # the same updates without it (Adam's steps on the KL's rounding noise) leave the change offered
            assert "grad_norm_unsafe_lane" not in stats[0] and "unsafe_lane_mass" not in stats[0]
            assert float(after[..., LEFT].mean()) > 0.9 * float(before[..., LEFT].mean())


def test_where_no_lane_is_unsafe_the_term_has_no_gradient(collected):
    batch = with_lanes(collected[0], unsafe_left=False)
    ac = actor(("head",))
    inputs, _ = update_inputs(ac, batch, one_step_ppo(unsafe_lane_coeff=5.0, head=HeadSpec(lane_change=True)))
    stats = ppo_update(inputs)
    assert stats["unsafe_lane_mass"] == 0.0 and stats["grad_norm_unsafe_lane"] == 0.0


def test_the_term_needs_a_lane_change_head():
    with pytest.raises(ConfigError, match=r"ppo: unsafe_lane_coeff=1.0 needs head.lane_change=true"):
        PPOConfig(unsafe_lane_coeff=1.0, head=HeadSpec(lane_change=False))
