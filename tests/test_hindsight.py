"""Hindsight criticality labels (``algos/hindsight.py``): an agent is followed by id wherever its slot moves, the
label is the dataset's closeness formula over the decision's next 6 s, an episode's end stops the look-ahead, and
decisions whose 6 s run past the batch are left unlabelled."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from focalad_rl import scene as S
from focalad_rl.algos.hindsight import (
    CRITICAL_KEY,
    KNOWN_KEY,
    TARGET_KEY,
    hindsight_criticality,
    write_hindsight_targets,
)
from focalad_rl.data.samples import CRITICAL_TIME_GAP

STEPS = 16
SPEED = 10.0  # m/s: the closeness scale is CRITICAL_TIME_GAP * 10 = 20 m
EGO_LENGTH, EGO_WIDTH = 5.0, 2.0
AGENT = 5  # the simulator id the tests follow


def frame(x: float | None, slot: int, other_id: int = 7) -> dict[str, torch.Tensor]:
    """One observation: vehicle AGENT at (x, 0) in ``slot`` (absent if x is None), and ``other_id`` in slot 1,
    60 m ahead in the next lane (never close)."""
    agents = torch.zeros(S.NUM_AGENTS, S.HISTORY_FRAMES, S.AGENT_FEATURES)
    valid = torch.zeros(S.NUM_AGENTS, S.HISTORY_FRAMES, dtype=torch.int8)
    ids = torch.full((S.NUM_AGENTS,), -1, dtype=torch.int64)
    if x is not None:
        agents[slot, -1, [0, 1, 6, 7]] = torch.tensor([x, 0.0, 5.0, 2.0])
        valid[slot, -1], ids[slot] = 1, AGENT
    agents[1, -1, [0, 1, 6, 7]] = torch.tensor([60.0, 3.5, 5.0, 2.0])
    valid[1, -1], ids[1] = 1, other_id
    ego_hist = torch.zeros(S.HISTORY_FRAMES, S.AGENT_FEATURES)
    ego_hist[-1, [2, 4, 6, 7]] = torch.tensor([1.0, SPEED, EGO_LENGTH, EGO_WIDTH])
    status = torch.zeros(S.EGO_STATUS_FEATURES)
    status[0] = SPEED
    return {"agents": agents, "agents_valid": valid, "agent_ids": ids, "ego_hist": ego_hist, "ego_status": status}


def batch_of(worlds: list[list[dict]], dones: list[set[int]]) -> TensorDict:
    """[rows, STEPS] batch: row r's root at step t is worlds[r][t], its next worlds[r][t + 1] (STEPS + 1 frames
    each); ``dones[r]``: the steps whose next observation ends the episode."""
    def stack(frames):
        return {k: torch.stack([f[k] for f in frames]) for k in frames[0]}
    root = [stack(w[:STEPS]) for w in worlds]
    nxt = [stack(w[1:STEPS + 1]) for w in worlds]
    done = torch.tensor([[t in d for t in range(STEPS)] for d in dones])[..., None]
    td = TensorDict({k: torch.stack([r[k] for r in root]) for k in root[0]}, batch_size=[len(worlds), STEPS])
    td["next"] = TensorDict({**{k: torch.stack([n[k] for n in nxt]) for k in nxt[0]}, "done": done},
                            batch_size=[len(worlds), STEPS])
    return td


def approaching(start: float = 60.0, rate: float = 3.0) -> list[dict]:
    """AGENT in the ego's lane closing ``rate`` m per decision from ``start`` m ahead, its slot 0 or 3 by turns."""
    return [frame(start - rate * a, slot=0 if a % 2 == 0 else 3) for a in range(STEPS + 1)]


def closeness(x: float) -> float:
    """The dataset's closeness of a same-lane car at centre distance x (m) ahead, at SPEED."""
    gap = max(0.0, x - (5.0 + EGO_LENGTH) / 2)
    return max(0.0, 1.0 - gap / (CRITICAL_TIME_GAP * SPEED))


def test_an_agent_is_followed_by_id_across_slots_and_scored_at_its_closest_in_the_next_6_s():
    labels, known = hindsight_criticality(batch_of([approaching()], [set()]))
    assert labels.shape == (1, STEPS, S.NUM_AGENTS) and known.shape == (1, STEPS)
    horizon = S.MOTION_STEPS
    assert known[0].tolist() == [t <= STEPS - horizon for t in range(STEPS)]  # later ones run past the batch
    for t in range(STEPS - horizon + 1):
        slot = 0 if t % 2 == 0 else 3  # the label sits where the agent is at the decision
        assert labels[0, t, slot] == pytest.approx(closeness(60.0 - 3.0 * (t + horizon)), abs=1e-5)
        assert float(labels[0, t, 1]) == 0.0  # 60 m ahead in the next lane: never close
        others = [i for i in range(S.NUM_AGENTS) if i not in (slot, 1)]
        assert float(labels[0, t, others].abs().max()) == 0.0
    assert float(labels[0, STEPS - horizon + 1:].abs().max()) == 0.0  # unlabelled decisions stay 0


def test_an_episode_end_stops_the_look_ahead_and_labels_the_decisions_before_it():
    # row 0: the agent stays far until the episode ends at step 2; after the reset a car with the same id sits
    # right beside the ego. Row 1: the plain approach, to show rows do not mix.
    far, near = frame(55.0, slot=0), frame(4.0, slot=2)
    worlds = [[far] * 4 + [near] * (STEPS - 3), approaching()]
    labels, known = hindsight_criticality(batch_of(worlds, [{2}, set()]))
    assert known[0, :3].all()  # their episode ended inside the batch: the future is over
    assert float(labels[0, :3].max()) == pytest.approx(closeness(55.0), abs=1e-5)  # the reset's car is not seen
    # the new episode's first decision (step 3) sees its car touch the ego at the next frame, in another slot
    assert known[0, 3] and labels[0, 3, 0] == pytest.approx(1.0) and labels[0, 4, 2] == pytest.approx(1.0)
    assert labels[1, 0, 0] == pytest.approx(closeness(60.0 - 3.0 * S.MOTION_STEPS), abs=1e-5)


def test_an_empty_slot_or_an_agent_that_leaves_scores_only_where_it_is_seen():
    worlds = [[frame(20.0, slot=0)] + [frame(None, slot=0)] * STEPS]
    labels, _ = hindsight_criticality(batch_of(worlds, [set()]))
    assert labels[0, 0, 0] == pytest.approx(closeness(20.0), abs=1e-5)  # only its decision's own frame
    assert float(labels[0, 1:].abs().max()) == 0.0  # gone: nothing to score


def test_the_written_target_is_pretrainings_with_the_hindsight_labels_as_critical():
    batch = batch_of([approaching()], [set()])
    write_hindsight_targets(batch, "critical")
    labels, known = hindsight_criticality(batch)
    assert torch.equal(batch[TARGET_KEY], labels) and torch.equal(batch[KNOWN_KEY], known)
    write_hindsight_targets(batch, "critical_or_leader")  # the car ahead in the ego's lane is its leader
    slot = torch.tensor([0 if t % 2 == 0 else 3 for t in range(STEPS)])
    assert torch.equal(batch[TARGET_KEY][0, torch.arange(STEPS), slot], torch.ones(STEPS))
    assert torch.equal(batch[CRITICAL_KEY], labels)
