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
:class:`IDMPlannerPolicy`   ``{}``                                       [12] IDM (+ optional MOBIL) from the
                                                                         observation alone
:class:`LookaheadExpertPo…  ``{}``                                       [12] the expert's path in a copy of the
                                                                         simulator (privileged: act(obs, env))
:class:`SearchExpertPolic…  ``{}``                                       [12] the first safe lane × acceleration
                                                                         candidate tried in copies of the
                                                                         simulator (privileged: act(obs, env);
                                                                         in ``search_expert_policy.py``)
:class:`FocalADPolicy`      ``{}``                                       [12] argmax plan mode's waypoints
:class:`EscapeRulePolicy`   ``{}``                                       [12] the pretrained plan, one lane over
                                                                         when a car closes fast (escape_rule.py)
:class:`SB3Policy`          ``{}`` or ``{"action": DiscreteMetaAction}``  [12] waypoints, or a meta-action index
:class:`StockAgentPolicy`   ``{}`` (plays the stock env itself)           a meta-action index for highway-env's
                                                                         Kinematics (stock_agent.py)
==========================  ===========================================  ===========================================
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file
from stable_baselines3 import PPO
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import FlattenExtractor

from focalad_rl import scene as S
from focalad_rl.action import trajectory_space
from focalad_rl.checkpoint import check_finite_outputs, load_checkpoint, load_refinement
from focalad_rl.data.shards import sha256_file
from focalad_rl.envs.idm_planner import IDMPlanner
from focalad_rl.envs.lookahead import LookaheadExpert
from focalad_rl.envs.simple_plans import constant_velocity_plan, null_action
from focalad_rl.envs.wrappers import flatten_scene, normalised_to_waypoints
from focalad_rl.evaluation.escape_rule import EscapeRulePolicy
from focalad_rl.evaluation.search_expert_policy import SearchExpertPolicy
from focalad_rl.evaluation.stock_agent import StockAgentPolicy
from focalad_rl.process_setup import resolve_device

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
        return null_action()


class ConstantVelocity:
    """Lane keeping at the current speed, blind to other agents (the adversaries' "bite" reference)."""

    name = "constant-velocity"

    @property
    def env_config(self) -> dict[str, Any]:
        return {}

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return constant_velocity_plan(obs)


class FocalADPolicy:
    """A FocalAD checkpoint (pretrained, fine-tuned or the no-ELAI baseline).

    Deterministic (default): the argmax plan mode's waypoints, plan_traj [Kp, 6, 2] at argmax plan_logits [Kp],
    flattened to [12] (x0, y0, …, x5, y5; ego frame, m) and clamped into the env's box. A checkpoint of
    ``focalad-rl finetune`` also carries its refinement head (:mod:`focalad_rl.model.refinement`): the plan is
    then refined by the head's mean (and the mode is the argmax of its corrected logits), exactly what
    fine-tuning's deterministic evaluation executes. ``stochastic=True`` samples mode and refinement instead
    (the policy PPO collected with; a pretrained checkpoint has no refinement, so only its mode is sampled).
    The value head in a fine-tuned checkpoint is ignored. After every ``act``, ``last_output`` holds the network's
    output TensorDict for that scene (batch [1], keys of :data:`focalad_rl.model.focalad.OUTPUT_KEYS`: e.g. ELAI's
    ``topk_index``, ``topk_valid``, ``alpha``), for measurements of what the acting network saw.

    Args:
        checkpoint: checkpoint directory (model.safetensors + config.json).
        name: row label; default the directory name.
        threads: torch CPU threads while acting (1: the pool already runs one episode per core).
        device: "cpu" (default: one scene at a time is fastest there), "cuda" or "auto"; resolved where the
            model loads, i.e. in each worker.
        stochastic: sample instead of taking the argmax mode and mean refinement.
        seed: seeds the sampling (stochastic only), so a rerun gives the same episodes.
    """

    def __init__(self, checkpoint: str | Path, name: str | None = None, threads: int = 1,
                 device: str = "cpu", stochastic: bool = False, seed: int = 0):
        self.env_config: dict[str, Any] = {}
        self.checkpoint = str(checkpoint)
        self.name = name or Path(checkpoint).name
        self.threads = threads
        self.device = device
        self.stochastic = stochastic
        self.seed = seed
        self._model = None
        self._refinement = None
        self._generator = None
        self.last_output = None

    @classmethod
    def from_modules(cls, model, refinement, name: str, stochastic: bool = False, seed: int = 0) -> FocalADPolicy:
        """An in-process adapter over live modules (fine-tuning scores what it trains; not picklable to workers)."""
        policy = cls(f"<in-memory {name}>", name=name, stochastic=stochastic, seed=seed)
        policy._model, policy._refinement = model, refinement
        return policy

    def __getstate__(self) -> dict[str, Any]:
        # workers reload from the path instead of unpickling weights
        return {**self.__dict__, "_model": None, "_refinement": None, "_generator": None, "last_output": None}

    @property
    def model(self):
        if self._model is None:
            torch.set_num_threads(self.threads)
            self._model, info, extra = load_checkpoint(self.checkpoint, map_location=resolve_device(self.device))
            self._refinement = load_refinement(self._model, info, extra)
        return self._model

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        model = self.model
        scene = S.scene_from_observation(obs).unsqueeze(0).to(next(model.parameters()).device)
        with torch.no_grad():
            out = model(scene)
            # a NaN plan would be clipped into the box and driven: refuse it, naming the checkpoint
            check_finite_outputs(out, ("plan_traj", "plan_logits"), f"{self.checkpoint} (closed loop)")
            self.last_output = out
            if self._refinement is None:
                logits = out["plan_logits"][0]
                best = int(torch.multinomial(logits.softmax(-1), 1, generator=self._rng())) if self.stochastic \
                    else int(logits.argmax())
                waypoints = out["plan_traj"][0, best].reshape(-1).cpu().numpy()
            else:
                dist = self._refinement.distribution(out, scene)
                choice = dist.sample(self._rng()) if self.stochastic else dist.deterministic
                waypoints = self._refinement.action(dist, out["plan_traj"], choice)[0].cpu().numpy()
        box = trajectory_space()
        return np.clip(waypoints, box.low, box.high).astype(np.float32)  # the env refuses points outside

    def _rng(self) -> torch.Generator:
        if self._generator is None:  # on the model's device: sampling CUDA tensors with a CPU generator raises
            device = next(self.model.parameters()).device
            self._generator = torch.Generator(device=device).manual_seed(self.seed)
        return self._generator


class SB3Policy:
    """A stable-baselines3 PPO policy trained by ``focalad-rl baseline-sb3``, acting deterministically.

    Loaded without unpickling: ``baseline-sb3`` writes beside ``model.zip`` the policy weights
    (``sb3_policy.safetensors``) and a JSON spec (``sb3_policy.json``: spaces, ``net_arch``, activation,
    variant, the zip's sha256), from which an ``ActorCriticPolicy`` is rebuilt. ``path`` may be the run
    directory, the spec file, or the ``.zip`` itself when the spec beside it records that zip's sha256.
    Any other ``.zip`` is refused: ``PPO.load`` unpickles parts of it (the learning-rate and clip schedules),
    and a crafted file runs code there. ``trust_pickle=True`` (``--trust-pickle``) loads such a file with
    ``PPO.load`` anyway; only for files you made yourself.

    The observation is flattened as in :class:`focalad_rl.envs.wrappers.FlattenScene`. The "trajectory" variant
    outputs [12] normalised actions in [-1, 1], mapped to waypoints by
    :func:`focalad_rl.envs.wrappers.normalised_to_waypoints`; "discrete" outputs a DiscreteMetaAction index.

    Args:
        path: run directory, ``sb3_policy.json``, or a ``.zip`` (see above).
        variant: "trajectory" or "discrete"; ``None`` reads it from the spec (or the saved action space).
        name: row label; default ``sb3-<variant>``.
        device: "cpu" (default; SB3's MlpPolicy gains nothing on a GPU), "cuda" or "auto".
        trust_pickle: allow ``PPO.load`` of a ``.zip`` no safe export vouches for (runs the file's pickles).
    """

    SPEC_FILE = "sb3_policy.json"
    WEIGHTS_FILE = "sb3_policy.safetensors"
    FORMAT = 1
    KIND = "sb3-actor-critic"
    #: activations a spec may name (looked up in torch.nn; nothing else is ever resolved from the file)
    ACTIVATIONS = ("Tanh", "ReLU", "ELU", "LeakyReLU", "GELU", "SiLU")

    def __init__(self, path: str | Path, variant: str | None = None, name: str | None = None,
                 device: str = "cpu", trust_pickle: bool = False):
        self.path, self.pickled = self._locate(Path(path), trust_pickle)
        self.device = device
        self._model = None
        if variant is None:
            if self.pickled:
                variant = "discrete" if hasattr(self.model.action_space, "n") else "trajectory"
            else:
                variant = self._spec().get("variant")
        if variant not in SB3_VARIANTS:
            raise ValueError(f"SB3Policy {self.path}: variant {variant!r} is not one of {list(SB3_VARIANTS)}")
        self.variant = variant
        self.name = name or f"sb3-{variant}"
        self.env_config = {"action": dict(DISCRETE_ACTION)} if variant == "discrete" else {}

    @classmethod
    def handles(cls, path: Path) -> bool:
        """Whether ``path`` looks like an SB3 policy: a ``.zip``, a spec file, or a directory holding one."""
        return (path.suffix == ".zip" and path.is_file()) or (path.name == cls.SPEC_FILE and path.is_file()) \
            or (path / cls.SPEC_FILE).is_file()

    @classmethod
    def _locate(cls, path: Path, trust_pickle: bool) -> tuple[str, bool]:
        """(directory of the safe export, False) or (the .zip, True); refuses an unvouched zip."""
        if path.is_dir() or path.name == cls.SPEC_FILE:
            directory = path if path.is_dir() else path.parent
            if not (directory / cls.SPEC_FILE).is_file():
                raise ValueError(f"{directory / cls.SPEC_FILE}: SB3 policy spec not found")
            return str(directory), False
        if path.suffix != ".zip" or not path.is_file():
            raise ValueError(f"{path}: not an SB3 policy (a run directory with {cls.SPEC_FILE}, or a .zip)")
        spec_path = path.parent / cls.SPEC_FILE
        if spec_path.is_file():
            recorded = cls._read_spec(spec_path).get("zip_sha256")
            if recorded == sha256_file(path):
                return str(path.parent), False  # the export written with this very zip: same weights, no pickle
            if not trust_pickle:
                raise ValueError(f"{path}: refused: its sha256 differs from the one {spec_path} records, so that "
                                 "export does not vouch for it, and PPO.load would unpickle it (a crafted .zip "
                                 "runs code); pass --trust-pickle only for a file you made yourself")
        if not trust_pickle:
            raise ValueError(f"{path}: refused to load an SB3 .zip without a safe export beside it: PPO.load "
                             "unpickles parts of it, so a crafted file runs code on this machine; use the run "
                             f"directory of focalad-rl baseline-sb3 ({cls.SPEC_FILE} + {cls.WEIGHTS_FILE}), or "
                             "pass --trust-pickle only for a file you made yourself")
        return str(path), True

    @classmethod
    def _read_spec(cls, path: Path) -> dict[str, Any]:
        try:
            spec = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            raise ValueError(f"{path}: unreadable SB3 policy spec ({type(err).__name__})") from None
        if not isinstance(spec, dict) or spec.get("kind") != cls.KIND or spec.get("format") != cls.FORMAT:
            raise ValueError(f"{path}: not an SB3 policy spec (expected kind {cls.KIND!r}, format {cls.FORMAT})")
        return spec

    def _spec(self) -> dict[str, Any]:
        return self._read_spec(Path(self.path) / self.SPEC_FILE)

    @classmethod
    def export(cls, model, directory: str | Path, variant: str, zip_path: str | Path | None = None) -> Path:
        """Write ``model``'s policy (an SB3 PPO ``MlpPolicy``) as ``sb3_policy.safetensors`` + ``sb3_policy.json``
        into ``directory``; ``zip_path`` (its ``PPO.save``) is fingerprinted so the zip can be named instead.
        Returns the spec path."""
        policy = model.policy
        params = policy._get_constructor_parameters()
        supported = (type(policy) is ActorCriticPolicy and not params["use_sde"]
                     and params["features_extractor_class"] is FlattenExtractor
                     and not params["features_extractor_kwargs"] and policy.share_features_extractor
                     and params["activation_fn"].__name__ in cls.ACTIVATIONS)
        if not supported:
            raise ValueError(f"SB3Policy.export: only a plain MlpPolicy (no SDE, flat features, one of "
                             f"{list(cls.ACTIVATIONS)}) can be exported, got {type(policy).__name__}")
        directory = Path(directory)
        tensors = {k: v.detach().cpu().contiguous() for k, v in policy.state_dict().items()}
        save_file(tensors, str(directory / cls.WEIGHTS_FILE))
        spec = {"format": cls.FORMAT, "kind": cls.KIND, "variant": variant,
                "observation_space": _space_to_json(policy.observation_space),
                "action_space": _space_to_json(policy.action_space),
                "net_arch": params["net_arch"], "activation": params["activation_fn"].__name__,
                "log_std_init": float(params["log_std_init"])}
        if zip_path is not None:
            spec["zip_sha256"] = sha256_file(zip_path)
        path = directory / cls.SPEC_FILE
        path.write_text(json.dumps(spec, indent=2, sort_keys=True) + "\n")
        return path

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_model": None}

    @property
    def model(self):
        """The SB3 policy (``ActorCriticPolicy``, or a whole ``PPO`` when pickled); ``predict`` either way."""
        if self._model is None:
            if self.pickled:
                # only with trust_pickle, see the class docstring
                self._model = PPO.load(self.path, device=resolve_device(self.device))
            else:
                self._model = self._rebuild(resolve_device(self.device))
        return self._model

    def _rebuild(self, device):
        """The ``ActorCriticPolicy`` of the spec, with the safetensors weights; nothing is unpickled."""
        spec_path = Path(self.path) / self.SPEC_FILE
        spec = self._spec()
        try:
            activation = spec["activation"]
            if activation not in self.ACTIVATIONS:
                raise ValueError(f"activation {activation!r} is not one of {list(self.ACTIVATIONS)}")
            net_arch = spec["net_arch"]
            if not (isinstance(net_arch, dict) and set(net_arch) == {"pi", "vf"} and all(
                    isinstance(w, int) and not isinstance(w, bool) and 0 < w <= 65536
                    for layers in net_arch.values() for w in layers)):
                raise ValueError(f"net_arch {net_arch!r} is not {{'pi': [widths], 'vf': [widths]}}")
            observation_space = _space_from_json(spec["observation_space"], "observation_space")
            action_space = _space_from_json(spec["action_space"], "action_space")
            log_std_init = float(spec.get("log_std_init", 0.0))
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(f"{spec_path}: bad SB3 policy spec: {err}") from None
        policy = ActorCriticPolicy(observation_space, action_space, lambda _: 0.0, net_arch=net_arch,
                                   activation_fn=getattr(torch.nn, activation), log_std_init=log_std_init)
        weights = Path(self.path) / self.WEIGHTS_FILE
        try:
            tensors = load_file(str(weights))
        except (SafetensorError, OSError, ValueError) as err:
            raise ValueError(f"{weights}: unreadable safetensors file ({err})") from None
        expected = policy.state_dict()
        if set(tensors) != set(expected):
            key = min(set(tensors) ^ set(expected))
            raise ValueError(f"{weights}: weights do not match the spec in {spec_path} ('{key}')")
        for key, value in tensors.items():
            if value.shape != expected[key].shape:
                raise ValueError(f"{weights}: '{key}' has shape {list(value.shape)}, {spec_path} implies "
                                 f"{list(expected[key].shape)}")
        policy.load_state_dict(tensors)
        policy.set_training_mode(False)
        return policy.to(device)

    def act(self, obs: dict[str, np.ndarray]) -> Any:
        action, _ = self.model.predict(flatten_scene(obs), deterministic=True)
        if self.variant == "discrete":
            return int(action)
        return normalised_to_waypoints(action)


def _space_to_json(space) -> dict[str, Any]:
    """A Box or Discrete space as JSON (bounds as one number when uniform)."""
    if hasattr(space, "n"):
        return {"type": "Discrete", "n": int(space.n)}
    low, high = np.asarray(space.low, dtype=np.float64), np.asarray(space.high, dtype=np.float64)
    uniform = low.size and np.all(low == low.flat[0]) and np.all(high == high.flat[0])
    return {"type": "Box", "shape": list(space.shape), "dtype": str(space.dtype),
            "low": float(low.flat[0]) if uniform else low.tolist(),
            "high": float(high.flat[0]) if uniform else high.tolist()}


def _space_from_json(data: dict[str, Any], key: str):
    """The inverse of :func:`_space_to_json`; raises ValueError naming ``key``."""
    kind = data.get("type") if isinstance(data, dict) else None
    if kind == "Discrete" and isinstance(data.get("n"), int) and data["n"] > 0:
        return gym.spaces.Discrete(data["n"])
    if kind == "Box" and data.get("dtype") in ("float32", "float64"):
        shape = tuple(int(d) for d in data["shape"])
        low, high = (np.broadcast_to(np.asarray(data[k], dtype=data["dtype"]), shape) for k in ("low", "high"))
        return gym.spaces.Box(low, high, shape=shape, dtype=data["dtype"])
    raise ValueError(f"{key} {data!r} is not a Box (float32/64) or Discrete space")


class IDMPlannerPolicy:
    """The rule-based :class:`focalad_rl.envs.idm_planner.IDMPlanner` (observation only; the bar every learned
    planner must clear). ``lane_change=True`` adds MOBIL lane changes (row ``idm-mobil-planner``)."""

    def __init__(self, lane_change: bool = False):
        self.lane_change = lane_change
        self.name = "idm-mobil-planner" if lane_change else "idm-planner"
        self.env_config: dict[str, Any] = {}
        self._planner = None

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        if self._planner is None:
            self._planner = IDMPlanner(lane_change=self.lane_change)
        return self._planner.plan(obs)


class LookaheadExpertPolicy:
    """The privileged :class:`focalad_rl.envs.lookahead.LookaheadExpert`: plans by letting the expert drive a copy
    of the simulator, through the same 2 Hz waypoint interface. ``privileged`` tells the evaluator to pass the
    env: ``act(obs, env)``."""

    name = "lookahead-expert"
    privileged = True

    def __init__(self):
        self.env_config: dict[str, Any] = {}
        self._planner = None

    def act(self, obs: dict[str, np.ndarray], env=None) -> np.ndarray:
        if env is None:
            raise ValueError("lookahead-expert is privileged: act(obs, env) needs the running env")
        if self._planner is None:
            self._planner = LookaheadExpert()
        return self._planner.plan(env)


#: the reference rows every closed-loop table carries by default, by name: privileged (expert, lookahead), rule-based
#: and PPO-free (idm, idm-mobil, the escape rule on the pretrained plan), and the trivial floor
REFERENCE_POLICIES = ("expert", "lookahead-expert", "idm-planner", "idm-mobil-planner", "escape-rule",
                      "constant-velocity")
#: every policy buildable by name; search-expert (the solvable bound) is opt-in: ~3x a network's cost per episode
BASELINE_NAMES = (*REFERENCE_POLICIES, "search-expert")


def policy_from_spec(spec: str, device: str = "cpu", trust_pickle: bool = False) -> EvaluablePolicy:
    """A policy from a command-line word: a name of :data:`BASELINE_NAMES`, a checkpoint directory or an SB3
    run directory / .zip (a .zip only with its safe export beside it, or ``trust_pickle``, see
    :class:`SB3Policy`); networks act on ``device``. ``LABEL=WORD`` names the policy's row ``LABEL`` (e.g.
    ``ppo-s1=runs/finetune/s1/checkpoints/last``, whose directory name alone would be "last")."""
    label, sep, rest = spec.partition("=")
    if sep and label and rest and not Path(spec).exists():
        policy = policy_from_spec(rest, device, trust_pickle)
        policy.name = label
        return policy
    if spec == "expert":
        return ExpertPolicy()
    if spec == "constant-velocity":
        return ConstantVelocity()
    if spec in ("idm-planner", "idm-mobil-planner"):
        return IDMPlannerPolicy(lane_change=spec == "idm-mobil-planner")
    if spec == "lookahead-expert":
        return LookaheadExpertPolicy()
    if spec == "escape-rule":
        return EscapeRulePolicy(device=device)
    if spec == "search-expert":
        return SearchExpertPolicy()
    path = Path(spec)
    if StockAgentPolicy.handles(path):
        return StockAgentPolicy(path, device=device)
    if SB3Policy.handles(path):
        return SB3Policy(path, device=device, trust_pickle=trust_pickle)
    if (path / "config.json").is_file():
        return FocalADPolicy(path, device=device)
    raise ValueError(f"policy {spec!r}: not one of {list(BASELINE_NAMES)}, a checkpoint directory "
                     "(with config.json) or an SB3 .zip file")
