"""Behaviour cloning of SB3's ``MlpPolicy`` on expert samples: the warm start of the SB3 baseline.

``train_sb3_baseline`` (algos/sb3_baseline.py) calls :func:`clone_expert` on the fresh PPO policy when
``bc_data`` is set, then runs PPO from the cloned weights. Only the "trajectory" variant can be cloned: the
dataset's target is a waypoint plan, and nothing in it says which meta-action the expert took.

The supervised pairs, one per dataset sample with a full 3 s target (``ego_future_valid`` all true):

* observation [FLAT_SIZE]: :func:`focalad_rl.envs.wrappers.flatten_scene` of the sample's scene keys, the very
  function :class:`FlattenScene` applies to the env's observation, so the clone sees what PPO will see;
* target [12]: the expert's plan ``ego_future[:, :2]`` (x0, y0, …, x5, y5 in m, t = 0.5 … 3 s: the action's
  layout) in :class:`NormalisedTrajectory`'s box, by :func:`waypoints_to_normalised` (the inverse of the map the
  wrapper applies; entries outside the box are clipped, as the forward map clips them).

The loss is the mean squared error of the Gaussian policy's mean, ``policy.get_distribution(obs)``'s mean (the
path PPO's log-probabilities take), over the 12 dims. Not the log-likelihood with σ learnt alongside: for any
σ the likelihood's best mean is this least-squares fit, and a jointly learnt σ shrinks on the easy dims and
rescales their gradients by 1/σ². σ is set afterwards instead: to ``log_std`` when given, else per dim to the
residual RMS of the fitted mean on the train samples — the maximum-likelihood σ of that mean, so PPO explores
as far as the clone is wrong and no further. Only the actor learns (``mlp_extractor.policy_net``,
``action_net``); the critic, untouched, is PPO's to fit.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from stable_baselines3.common.policies import ActorCriticPolicy
from tensordict import TensorDict

from focalad_rl import scene as S
from focalad_rl.config import ConfigError
from focalad_rl.data import DatasetError
from focalad_rl.data.dataset import open_split
from focalad_rl.envs.wrappers import flatten_scene, waypoints_to_normalised

LOG_STD_FLOOR = math.log(0.01)  # a dim the clone fits almost exactly still explores a little
EVAL_CHUNK = 4096  # samples per forward pass when scoring a whole split


@dataclass
class ExpertPairs:
    """The supervised pairs of one split.

    Attributes:
        observations: [B, FLAT_SIZE] float32, what FlattenScene gives the policy in each sample's scene.
        actions: [B, 12] float32 in [-1, 1], the expert's plan in NormalisedTrajectory's box.
        dropped: samples left out for a partial 3 s target.
        clipped_share: share of the B × 12 target entries that lay outside the box and were clipped.
    """

    observations: np.ndarray
    actions: np.ndarray
    dropped: int
    clipped_share: float

    def __len__(self) -> int:
        return int(self.actions.shape[0])


def scene_observations(scenes: TensorDict) -> np.ndarray:
    """[B, FLAT_SIZE] float32: :func:`flatten_scene` of each sample of ``scenes`` (batch [B])."""
    arrays = {key: scenes.get(key).numpy() for key in S.OBSERVATION_KEYS}
    return np.stack([flatten_scene({key: value[i] for key, value in arrays.items()})
                     for i in range(int(scenes.batch_size[0]))]).astype(np.float32, copy=False)


def expert_actions(ego_future: np.ndarray) -> tuple[np.ndarray, int]:
    """Plan targets [B, 6, 3] (x, y in m, heading) → ([B, 12] float32 normalised actions, clipped to [-1, 1];
    how many of the B × 12 entries lay outside the box and were clipped)."""
    waypoints = np.asarray(ego_future, dtype=np.float64)[..., :2].reshape(-1, 2 * S.PLAN_STEPS)
    outside = int((np.abs(waypoints_to_normalised(waypoints, clip=False)) > 1.0).sum())
    return waypoints_to_normalised(waypoints), outside


def load_expert_pairs(root: str | Path, split: str) -> ExpertPairs:
    """The supervised pairs of ``split`` of the dataset at ``root``, read shard by shard (only the observation
    keys and the plan target); :class:`ConfigError` naming ``bc_data`` and the split if they cannot be read."""
    try:
        scenes = open_split(root, split)
    except DatasetError as err:
        raise ConfigError(f"baseline-sb3: bc_data={str(root)!r}, split {split!r}: {err}") from None
    observations, actions, dropped, clipped = [], [], 0, 0
    for shard in scenes.shards:
        keep = shard.get("ego_future_valid").all(-1)
        dropped += int((~keep).sum())
        part = shard[keep.nonzero().squeeze(-1)]
        target, outside = expert_actions(part.get("ego_future").numpy())
        observations.append(scene_observations(part))
        actions.append(target)
        clipped += outside
    actions_all = np.concatenate(actions)
    if not len(actions_all):
        raise ConfigError(f"baseline-sb3: bc_data={str(root)!r}, split {split!r}: no sample has a full 3 s plan "
                          "target (ego_future_valid)")
    return ExpertPairs(np.concatenate(observations), actions_all, dropped, clipped / actions_all.size)


def action_mean(policy: ActorCriticPolicy, observations: torch.Tensor) -> torch.Tensor:
    """[B, 12] the Gaussian's mean for [B, FLAT_SIZE] observations: the path PPO's log-probabilities take."""
    return policy.get_distribution(observations).distribution.mean


def action_mse(policy: ActorCriticPolicy, pairs: ExpertPairs) -> float:
    """Mean squared error of the policy's action mean against the expert's normalised plan, over all pairs."""
    total = 0.0
    with torch.no_grad():
        for start in range(0, len(pairs), EVAL_CHUNK):
            obs, target = _tensors(policy, pairs, slice(start, start + EVAL_CHUNK))
            total += float(F.mse_loss(action_mean(policy, obs), target, reduction="sum"))
    return total / pairs.actions.size


def clone_expert(policy: ActorCriticPolicy, train: ExpertPairs, val: ExpertPairs | None, *, epochs: int,
                 batch_size: int, lr: float, seed: int, log_std: float | None = None) -> dict[str, Any]:
    """Fit ``policy``'s action mean to the expert (Adam on the actor only, shuffled minibatches seeded by
    ``seed``), then set its log σ (``log_std``, or the residual's; module docstring). Changes ``policy`` in place.

    Returns:
        JSON-ready metrics: sample counts, ``before`` / ``after`` MSE on train and val, per epoch the mean
        minibatch ``train_mse`` and the ``val_mse`` after the epoch, the final ``log_std`` [12] and ``wall_s``.
    """
    start_time = time.perf_counter()
    before = _scores(policy, train, val)
    params = [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters()]
    optimizer = torch.optim.Adam(params, lr=lr)
    generator = torch.Generator().manual_seed(seed)
    history = []
    for epoch in range(1, epochs + 1):
        policy.set_training_mode(True)
        order = torch.randperm(len(train), generator=generator)
        total = 0.0
        for first in range(0, len(train), batch_size):
            index = order[first:first + batch_size]
            obs, target = _tensors(policy, train, index)
            loss = F.mse_loss(action_mean(policy, obs), target)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            total += float(loss.detach()) * len(index)
        policy.set_training_mode(False)
        row = {"epoch": epoch, "train_mse": total / len(train)}
        if val is not None:
            row["val_mse"] = action_mse(policy, val)
        history.append(row)
    with torch.no_grad():
        residual = _residual_rms(policy, train)
        fitted = torch.log(residual).clamp_min(LOG_STD_FLOOR)
        policy.log_std.copy_(torch.full_like(fitted, log_std) if log_std is not None else fitted)
    return {"train_samples": len(train), "val_samples": len(val) if val is not None else 0,
            "dropped_samples": train.dropped + (val.dropped if val is not None else 0),
            "clipped_target_share": train.clipped_share, "before": before, "epochs": history,
            "after": _scores(policy, train, val), "log_std": [round(float(v), 4) for v in policy.log_std.detach()],
            "wall_s": round(time.perf_counter() - start_time, 2)}


def _scores(policy: ActorCriticPolicy, train: ExpertPairs, val: ExpertPairs | None) -> dict[str, float]:
    out = {"train_mse": action_mse(policy, train)}
    if val is not None:
        out["val_mse"] = action_mse(policy, val)
    return out


def _residual_rms(policy: ActorCriticPolicy, pairs: ExpertPairs) -> torch.Tensor:
    """[12] root-mean-square error of the action mean per dim over ``pairs``."""
    total = torch.zeros(pairs.actions.shape[1], dtype=torch.float64)
    for start in range(0, len(pairs), EVAL_CHUNK):
        obs, target = _tensors(policy, pairs, slice(start, start + EVAL_CHUNK))
        total += ((action_mean(policy, obs) - target) ** 2).sum(0).double().cpu()
    return (total / len(pairs)).sqrt().float().to(policy.log_std.device)


def _tensors(policy: ActorCriticPolicy, pairs: ExpertPairs, index) -> tuple[torch.Tensor, torch.Tensor]:
    """(observations, targets) of ``pairs[index]`` (a slice or an int64 tensor) on the policy's device."""
    if isinstance(index, torch.Tensor):
        index = index.numpy()
    obs = torch.from_numpy(pairs.observations[index])
    target = torch.from_numpy(pairs.actions[index])
    return obs.to(policy.device), target.to(policy.device)
