"""Hindsight criticality: ELAI's score target read off the fine-tuning batch's own episodes.

Pretraining teaches ELAI's scores which agents matter from nominal driving, where a car seldom comes close to the
ego. The fine-tuning batch holds the adversarial episodes where cars do, and each collected decision's next 6 s
are in it. This module labels every decision the way the dataset labels its samples
(:func:`focalad_rl.data.samples.criticality`: how close the agent comes to the ego over the decision's frame and
the next 12 decisions), from what the collected episode did, so that

    hindsight_score_coeff · BCE(sigmoid(scores(s_t)), target_t)   over present agents of labelled decisions

can teach ELAI where the threats were. The target is pretraining's (the finetune section's ``imitation``
``score_target``, e.g. these labels or the in-lane leader); nothing here is read when acting.

How a decision t of one env row is labelled: the agent in slot i at t (``agent_ids``, the simulator's stable id
per slot, -1 empty) is looked up in each later observation of the same episode, t+1 .. t+12 (the ``next``
observations of steps t .. t+11), by id, wherever its slot moved; its box there and the ego's (at that frame's
origin) give one closeness per frame with the time-gap scale of the ego's speed at t; the label is the largest.
Each frame is in its own ego frame rather than the decision's: on these straight roads that differs by the
ego's heading change, a few degrees. A decision is labelled when its 6 s lie in the batch or its episode ended
first (a crash, a time limit: the future is over, as a logged episode's is); the last decisions of a batch
whose episode goes on past it are not (``known`` false) and the loss leaves them out.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase

from focalad_rl import scene as S
from focalad_rl.data.samples import criticality
from focalad_rl.losses.imitation import score_target

IDS_KEY = "agent_ids"  # [.., N] int64 simulator id per agent slot (-1 empty): the env's info, read each step
TARGET_KEY = "hindsight_target"  # [.., N] the score target of each decision
KNOWN_KEY = "hindsight_known"  # [..] bool: the decision's 6 s are in the batch (or its episode ended first)
CRITICAL_KEY = "hindsight_critical"  # [.., N] the hindsight criticality labels alone, for the logs
_X, _Y, _LENGTH, _WIDTH = (S.AGENT_FEATURE_NAMES.index(name) for name in ("x", "y", "length", "width"))


def hindsight_criticality(batch: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
    """(labels [.., T, N] float32 in [0, 1], known [.., T] bool) of a collected ``batch`` [.., T] (time last).

    Reads ``agent_ids``, ``agents``, ``agents_valid``, ``ego_hist``, ``ego_status`` at the root and in ``next``,
    and ``("next", "done")``. Labels of decisions that are not known are 0.
    """
    shape = batch.shape
    flat = batch.reshape(-1, shape[-1]) if len(shape) > 1 else batch.unsqueeze(0)
    rows, steps = flat.shape
    ids = flat[IDS_KEY].long().numpy()
    next_ids = flat["next", IDS_KEY].long().numpy()
    done = flat["next", "done"].reshape(rows, steps).numpy()
    boxes, valid = _agent_boxes(flat)
    next_boxes, next_valid = _agent_boxes(flat["next"])
    ego_size = flat["ego_hist"][..., -1, _LENGTH:_WIDTH + 1].numpy()  # [R, T, 2]
    next_ego_size = flat["next", "ego_hist"][..., -1, _LENGTH:_WIDTH + 1].numpy()
    speed = flat["ego_status"][..., 0].numpy()
    labels = np.zeros((rows, steps, S.NUM_AGENTS), dtype=np.float32)
    known = np.zeros((rows, steps), dtype=bool)
    frames = S.MOTION_STEPS + 1  # the decision's own frame and the next 12
    for r in range(rows):
        for t in range(steps):
            # later frames of the same episode: next of steps t .. t+11, stopping after the step that ends it
            later = []
            for s in range(t, min(t + S.MOTION_STEPS, steps)):
                later.append(s)
                if done[r, s]:
                    break
            known[r, t] = len(later) == S.MOTION_STEPS or bool(done[r, later[-1]])
            if not known[r, t]:
                continue
            agent = np.zeros((S.NUM_AGENTS, frames, 5))
            agent_valid = np.zeros((S.NUM_AGENTS, frames), dtype=bool)
            ego = np.zeros((frames, 5))
            ego_valid = np.zeros(frames, dtype=bool)
            agent[:, 0], agent_valid[:, 0] = boxes[r, t], valid[r, t] & (ids[r, t] >= 0)
            ego[0, 3:5], ego_valid[0] = ego_size[r, t], True
            for f, s in enumerate(later, start=1):
                match = (ids[r, t][:, None] == next_ids[r, s][None, :]) & (ids[r, t] >= 0)[:, None]
                found = match.any(1)
                slot = match.argmax(1)
                agent[:, f] = next_boxes[r, s][slot]
                agent_valid[:, f] = found & next_valid[r, s][slot]
                ego[f, 3:5], ego_valid[f] = next_ego_size[r, s], True
            labels[r, t] = criticality(agent, agent_valid, ego, ego_valid, float(speed[r, t]))
    return (torch.from_numpy(labels).reshape(*shape, S.NUM_AGENTS), torch.from_numpy(known).reshape(shape))


def write_hindsight_targets(batch: TensorDictBase, target: str) -> None:
    """Write TARGET_KEY, KNOWN_KEY and CRITICAL_KEY into ``batch`` [.., T]: pretraining's score ``target``
    (``losses/imitation.py``: ``critical``, ``critical_or_leader``, ...) with the hindsight labels as
    ``critical``, read at each decision's own scene."""
    labels, known = hindsight_criticality(batch)
    scene = TensorDict({"critical": labels, **S.with_bool_masks({k: batch[k] for k in
                                                                 ("agents", "agents_valid", "ego_hist",
                                                                  "ego_status")})}, batch_size=batch.shape)
    batch[TARGET_KEY] = score_target(scene, target).to(torch.float32)
    batch[KNOWN_KEY] = known
    batch[CRITICAL_KEY] = labels


def _agent_boxes(scenes: TensorDictBase) -> tuple[np.ndarray, np.ndarray]:
    """([R, T, N, 5] x, y, heading 0, length, width of each agent now, [R, T, N] bool present now) in the scene's
    ego frame (heading is unused by the closeness)."""
    now = scenes["agents"][..., -1, :].numpy()
    boxes = np.zeros((*now.shape[:-1], 5))
    boxes[..., 0], boxes[..., 1] = now[..., _X], now[..., _Y]
    boxes[..., 3], boxes[..., 4] = now[..., _LENGTH], now[..., _WIDTH]
    return boxes, scenes["agents_valid"][..., -1].numpy().astype(bool)
