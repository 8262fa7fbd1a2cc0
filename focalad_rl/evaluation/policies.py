"""Evaluable policies: the small adapters the closed-loop evaluator drives.

Every adapter has ``name`` (the row label in tables and metrics.json), ``env_config`` (the env config keys it
needs, merged over the protocol's) and ``act(obs) -> action`` for one env observation (the scene dict of numpy
arrays). Adapters are picklable before first use and load their weights lazily, so the spawn pool of
:mod:`focalad_rl.evaluation.closed_loop` ships a path, not a model, to each worker.

==========================  ===========================================  ===========================================
adapter                     env_config                                   action
==========================  ===========================================  ===========================================
:class:`ExpertPolicy`       ``{"ego_driver": "expert"}``                  ignored (the privileged IDM/MOBIL expert
                                                                         drives inside the simulator)
:class:`ConstantVelocity`   ``{}``                                       [12] lane keeping at the current speed
:class:`FocalADPolicy`      ``{}``                                       [12] argmax plan mode's waypoints
:class:`SB3Policy`          ``{}`` or ``{"action": DiscreteMetaAction}``  [12] waypoints, or a meta-action index
==========================  ===========================================  ===========================================
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Protocol

import numpy as np

from focalad_rl import scene as S

DISCRETE_ACTION = {"type": "DiscreteMetaAction"}
SB3_VARIANTS = ("trajectory", "discrete")


class EvaluablePolicy(Protocol):
    """What the closed-loop evaluator needs from a policy."""

    name: str
    env_config: dict[str, Any]

    def act(self, obs: dict[str, np.ndarray]) -> Any:
        """The action for one env observation (scene dict, unbatched)."""


class ExpertPolicy:
    """The privileged IDM/MOBIL expert: it drives the ego inside the simulator, the action is ignored."""

    name = "expert"

    @property
    def env_config(self) -> dict[str, Any]:
        return {"ego_driver": "expert"}

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        from focalad_rl.envs.policies import null_action

        return null_action()


class ConstantVelocity:
    """Lane keeping at the current speed, blind to other agents (the adversaries' "bite" reference)."""

    name = "constant-velocity"

    @property
    def env_config(self) -> dict[str, Any]:
        return {}

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        from focalad_rl.envs.policies import constant_velocity_plan

        return constant_velocity_plan(obs)


class FocalADPolicy:
    """A FocalAD checkpoint (pretrained, fine-tuned or the no-ELAI baseline), evaluated deterministically.

    The action is the argmax plan mode's waypoints, plan_traj [Kp, 6, 2] at argmax plan_logits [Kp], flattened
    to [12] (x0, y0, …, x5, y5; ego frame, m) and clamped into the env's box — the first 12 entries of
    :attr:`focalad_rl.algos.plan_distribution.PlanDistribution.mode`. A fine-tuned checkpoint stores its value
    head (and other extra modules) beside the model; they are ignored here.

    Args:
        checkpoint: checkpoint directory (model.safetensors + config.json).
        name: row label; default the directory name.
        threads: torch CPU threads while acting (1: the pool already runs one episode per core).
        device: "cpu" (default: one scene at a time is fastest there), "cuda" or "auto"; resolved where the
            model loads, i.e. in each worker.
    """

    def __init__(self, checkpoint: str | Path, name: str | None = None, threads: int = 1,
                 device: str = "cpu"):
        self.env_config: dict[str, Any] = {}
        self.checkpoint = str(checkpoint)
        self.name = name or Path(checkpoint).name
        self.threads = threads
        self.device = device
        self._model = None

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_model": None}  # workers reload from the path instead of unpickling weights

    @property
    def model(self):
        if self._model is None:
            import torch

            from focalad_rl.checkpoint import load_checkpoint
            from focalad_rl.runtime import resolve_device

            torch.set_num_threads(self.threads)
            self._model, _, _ = load_checkpoint(self.checkpoint, map_location=resolve_device(self.device))
        return self._model

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        import torch

        from focalad_rl.envs.actions import trajectory_space

        model = self.model
        scene = S.scene_from_observation(obs).unsqueeze(0).to(next(model.parameters()).device)
        with torch.no_grad():
            out = model(scene)
        best = int(out["plan_logits"][0].argmax())
        waypoints = out["plan_traj"][0, best].reshape(-1).cpu().numpy()
        box = trajectory_space()
        return np.clip(waypoints, box.low, box.high).astype(np.float32)  # the env refuses points outside


class SB3Policy:
    """A stable-baselines3 PPO model saved by ``focalad-rl baseline-sb3``, acting deterministically.

    Security: ``PPO.load`` unpickles parts of the .zip (e.g. the learning-rate schedule), which can run code.
    Only load .zip files this project produced itself (``focalad-rl baseline-sb3``), never downloaded ones.

    The observation is flattened as in :class:`focalad_rl.envs.wrappers.FlattenScene`. The "trajectory" variant
    outputs [12] normalised actions in [-1, 1], mapped to waypoints by
    :func:`focalad_rl.algos.sb3_baseline.normalised_to_waypoints`; "discrete" outputs a DiscreteMetaAction index.

    Args:
        path: the model .zip.
        variant: "trajectory" or "discrete"; ``None`` reads it from the saved action space (Discrete or Box).
        name: row label; default ``sb3-<variant>``.
        device: "cpu" (default; SB3's MlpPolicy gains nothing on a GPU), "cuda" or "auto".
    """

    def __init__(self, path: str | Path, variant: str | None = None, name: str | None = None,
                 device: str = "cpu"):
        self.path = str(path)
        self.device = device
        self._model = None
        if variant is None:
            variant = "discrete" if hasattr(self.model.action_space, "n") else "trajectory"
        if variant not in SB3_VARIANTS:
            raise ValueError(f"SB3Policy: variant {variant!r} is not one of {list(SB3_VARIANTS)}")
        self.variant = variant
        self.name = name or f"sb3-{variant}"
        self.env_config = {"action": dict(DISCRETE_ACTION)} if variant == "discrete" else {}

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_model": None}

    @property
    def model(self):
        if self._model is None:
            from stable_baselines3 import PPO

            from focalad_rl.runtime import resolve_device

            # our own files only, see the class docstring
            self._model = PPO.load(self.path, device=resolve_device(self.device))
        return self._model

    def act(self, obs: dict[str, np.ndarray]) -> Any:
        from focalad_rl.envs.wrappers import flatten_scene

        action, _ = self.model.predict(flatten_scene(obs), deterministic=True)
        if self.variant == "discrete":
            return int(action)
        from focalad_rl.algos.sb3_baseline import normalised_to_waypoints

        return normalised_to_waypoints(action)


BASELINE_NAMES = ("expert", "constant-velocity")


def policy_from_spec(spec: str, device: str = "cpu") -> EvaluablePolicy:
    """A policy from a command-line word: "expert", "constant-velocity", a checkpoint directory or an SB3
    .zip; networks act on ``device``. ``LABEL=WORD`` names the policy's row ``LABEL`` (e.g.
    ``ppo-s1=runs/finetune/s1/checkpoints/last``, whose directory name alone would be "last")."""
    label, sep, rest = spec.partition("=")
    if sep and label and rest and not Path(spec).exists():
        policy = policy_from_spec(rest, device)
        policy.name = label
        return policy
    if spec == "expert":
        return ExpertPolicy()
    if spec == "constant-velocity":
        return ConstantVelocity()
    path = Path(spec)
    if path.suffix == ".zip" and path.is_file():
        return SB3Policy(path, device=device)
    if (path / "config.json").is_file():
        return FocalADPolicy(path, device=device)
    raise ValueError(f"policy {spec!r}: not one of {list(BASELINE_NAMES)}, a checkpoint directory "
                     "(with config.json) or an SB3 .zip file")
