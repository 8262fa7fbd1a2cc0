"""Scenario-suite parameters: the env config's typed schema, and the one-line errors for bad values.

highway-env configures environments with plain dicts; :class:`EnvParams` is the schema for the keys our suite
adds (and the highway-env keys it constrains), written with :func:`focalad_rl.config.param` like every command's
config, so each key's default, bounds, choices and doc are stated once (docs/config.md is generated from them).
:func:`check_env_config` raises ``ValueError`` naming the key, the value and the allowed range, so a typo never
silently falls back to a default.

It checks the dict as given rather than building an :class:`EnvParams` from it (``config.load_config_dict``):
highway-env hands the env that dict itself, so nothing may be coerced (an integer key accepts ``4.0`` and keeps
it), keys outside the schema pass through (:data:`PASSTHROUGH`), and the errors read ``env config 'key' ...``.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from focalad_rl.config import ConfigError, param, to_dict
from focalad_rl.constants import SPEED_LIMIT
from focalad_rl.scene import POLICY_FREQUENCY, SIMULATION_FREQUENCY


@dataclass(frozen=True)
class RewardParams:
    """Reward weights (see envs/rewards.py for what each term measures and why the defaults)."""

    progress: float = param(1.0, low=0.0, high=100.0, doc="weight of forward speed / reward_speed, clipped to [0, 1]")
    lane_centre: float = param(0.1, low=0.0, high=100.0, doc="weight of closeness to the lane centre, in [0, 1]")
    collision: float = param(10.0, low=0.0, high=1e4, doc="penalty subtracted once on collision (the episode ends)")
    offroad: float = param(10.0, low=0.0, high=1e4,
                           doc="penalty subtracted once on leaving the road (the episode ends)")
    ttc: float = param(0.0, low=0.0, high=100.0,
                       doc="weight of the time-to-collision penalty max(0, 1 - ttc/ttc_threshold)")
    jerk: float = param(0.0, low=0.0, high=100.0,
                        doc="weight of the comfort penalty |jerk| / jerk_scale, clipped to 1")
    reward_speed: float = param(30.0, low=1.0, high=60.0, doc="speed (m/s) that earns the full progress reward")
    ttc_threshold: float = param(3.0, low=0.1, high=20.0, doc="TTC (s) below which the ttc penalty starts")
    jerk_scale: float = param(10.0, low=0.1, high=100.0, doc="jerk (m/s^3) that costs the full jerk penalty")


@dataclass(frozen=True)
class DetectionNoiseParams:
    """Detection noise on the observed agents (envs/observation.py)."""

    enabled: bool = param(False, doc="add detection noise to the observed agents")
    position_std: float = param(0.3, low=0.0, high=10.0, doc="m")
    heading_std: float = param(0.03, low=0.0, high=1.0, doc="rad")
    velocity_std: float = param(0.3, low=0.0, high=10.0, doc="m/s")
    miss_probability: float = param(0.05, low=0.0, high=1.0, doc="chance an agent is missing from a frame")
    false_positives: float = param(0.0, low=0.0, high=16.0, doc="expected ghost agents per frame (Poisson rate)")


@dataclass(frozen=True)
class ExpertLapseParams:
    """Expert lapses (DART-style perturbations for data collection; ``ego_driver: expert`` only). During a lapse
    the expert holds one acceleration and its lane, ignoring every leader; afterwards it recovers from wherever
    that left it. The data builder drops samples whose 3 s ego future overlaps a lapse, so the planner learns only
    the recovery, from states its own mistakes lead to (a closing gap after its history said "keep
    accelerating")."""

    rate: float = param(0.0, low=0.0, high=2.0, doc="lapses started per second of driving (0 = off)")
    # long and hard enough to reach the states a copycat planner drives into: too fast, gap closing
    min_duration: float = param(1.5, low=0.5, high=10.0, doc="s, rounded to decision steps")
    max_duration: float = param(5.0, low=0.5, high=10.0, doc="s, rounded to decision steps")
    min_acceleration: float = param(0.5, low=-5.0, high=5.0, doc="m/s² held during a lapse, drawn uniformly")
    max_acceleration: float = param(2.5, low=-5.0, high=5.0, doc="m/s²")


@dataclass(frozen=True)
class AdversaryPoolParams:
    """Mined adversaries for training (``focalad/adversarial-v0`` only; envs/pool_reader.py): a share of the
    mixture's adversarial episodes replays entries of a pool file that the trainer refreshes."""

    file: str = param("", doc="pool file (JSON) re-read when it changes; empty = no pool")
    share: float = param(0.0, low=0.0, high=1.0,
                         doc="share of the adversarial episodes drawn from the pool (nominal share kept)")


@dataclass(frozen=True)
class EnvParams:
    """The suite's env config: ``gym.make(id, config={...})`` takes any subset of these keys (nested sections
    key by key: the others keep their defaults) plus highway-env's own keys in :data:`PASSTHROUGH`."""

    lanes_count: int = param(4, low=2, high=5, doc="main-road lanes")
    traffic_count: int = param(12, low=0, high=30, doc="background vehicles kept in the window around the ego")
    window_ahead: float = param(120.0, low=30.0, high=400.0, doc="m of traffic simulated ahead of the ego")
    window_behind: float = param(60.0, low=20.0, high=400.0, doc="m of traffic simulated behind the ego")
    duration: float = param(15.0, low=1.0, high=300.0, doc="s of an episode (after warm-up)")
    warmup: float = param(1.5, low=1.5, high=10.0, doc="s simulated before the first decision, to fill the history")
    ego_speed: float = param(25.0, low=5.0, high=35.0, doc="initial ego speed, m/s")
    speed_limit: float = param(SPEED_LIMIT, low=10.0, high=40.0, doc="m/s")
    difficulty: float = param(0.5, low=0.0, high=1.0, doc="0 = mild adversary, 1 = the hardest within the ranges")
    ego_driver: str = param("policy", choices=("policy", "expert"),
                            doc="'policy' executes the action; 'expert' lets the privileged expert drive")
    fast_simulation: bool = param(True, doc="use the exact fast road/vehicle layer (envs/fast/)")
    simulation_frequency: int = param(SIMULATION_FREQUENCY, low=1, high=100, doc="Hz")
    policy_frequency: int = param(POLICY_FREQUENCY, low=1, high=10, doc="Hz; the scene history assumes 2 Hz")
    adversarial_probability: float = param(1.0, low=0.0, high=1.0, doc="mixture only: share of adversarial episodes")
    offroad_terminal: bool = param(True, doc="end the episode when the ego leaves the road")
    reward: RewardParams = field(default_factory=RewardParams)
    detection_noise: DetectionNoiseParams = field(default_factory=DetectionNoiseParams)
    expert_lapses: ExpertLapseParams = field(default_factory=ExpertLapseParams)
    adversary_pool: AdversaryPoolParams = field(default_factory=AdversaryPoolParams)


def _fields(schema: type) -> dict[str, tuple[dataclasses.Field, Any]]:
    """name → (field, type) of a schema, in declaration order."""
    hints = typing.get_type_hints(schema)
    return {f.name: (f, hints[f.name]) for f in dataclasses.fields(schema)}


#: The top-level keys holding a value, and the keys holding a dict checked key by key against its own schema.
KEYS = {name: spec for name, spec in _fields(EnvParams).items() if not dataclasses.is_dataclass(spec[1])}
SECTIONS = {name: _fields(kind) for name, (_, kind) in _fields(EnvParams).items() if dataclasses.is_dataclass(kind)}


def _check(key: str, value: Any, spec: tuple[dataclasses.Field, Any]) -> None:
    """``value`` against one key's type and its ``param()`` choices or range."""
    field_, kind = spec
    meta = field_.metadata
    if meta["choices"] is not None:
        if value not in meta["choices"]:
            raise ValueError(f"env config '{key}' = {value!r} is not one of {list(meta['choices'])}")
        return
    if kind is bool:
        if not isinstance(value, bool):
            # ValueError, not TypeError: every bad env config raises the one documented type
            raise ValueError(f"env config '{key}' expects true/false, got {value!r}")
        return
    if kind in (int, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"env config '{key}' expects a finite number, got {value!r}")
        if kind is int and int(value) != value:
            raise ValueError(f"env config '{key}' expects an integer, got {value!r}")
        low, high = meta["low"], meta["high"]
        if (low is not None and value < low) or (high is not None and value > high):
            raise ValueError(f"env config '{key}' = {value!r} is out of range [{low}, {high}]")


#: highway-env's own keys we accept untouched (rendering, etc.).
PASSTHROUGH = {"observation", "action", "screen_width", "screen_height", "centering_position", "scaling",
               "show_trajectories", "render_agent", "offscreen_rendering", "manual_control",
               "real_time_rendering", "other_vehicles_type", "neighbour_vehicles_connected_lanes",
               "scenario_weights", "adversary", "curriculum"}


def default_env_config() -> dict[str, Any]:
    """Every key of :class:`EnvParams` at its default, sections as dicts (a fresh copy each call)."""
    return to_dict(EnvParams())


def check_config_type(config: Any) -> None:
    """``gym.make(..., config=X)``: X must be a mapping of keys (or ``None``); raise a one-line ``ValueError``."""
    if config is not None and not isinstance(config, Mapping):
        raise ValueError(f"env config must be a dict of keys (e.g. {{'difficulty': 0.7}}), got "
                         f"{type(config).__name__} {config!r}"[:200])


def check_env_config(config: dict[str, Any], extra_keys: set[str] = frozenset()) -> None:
    """Validate a full env config; raise ``ValueError`` naming the first bad key."""
    check_config_type(config)
    for key, value in config.items():
        if key in KEYS:
            _check(key, value, KEYS[key])
        elif key in SECTIONS:
            if not isinstance(value, dict):
                raise ValueError(f"env config '{key}' must be a dict, got {value!r}")
            specs = SECTIONS[key]
            for sub, sub_value in value.items():
                if sub not in specs:
                    raise ValueError(f"env config '{key}.{sub}' is unknown (known: {', '.join(specs)})")
                _check(f"{key}.{sub}", sub_value, specs[sub])
        elif key not in PASSTHROUGH and key not in extra_keys:
            raise ValueError(f"env config '{key}' is unknown (known: {', '.join(sorted(KEYS))}, "
                             f"{', '.join(sorted(SECTIONS))})")
    pool_file = config.get("adversary_pool", {}).get("file", "")
    if not isinstance(pool_file, str):
        raise ValueError(f"env config 'adversary_pool.file' expects a path string, got {pool_file!r}")  # noqa: TRY004
    lapses = config.get("expert_lapses", {})
    for low, high in (("min_duration", "max_duration"), ("min_acceleration", "max_acceleration")):
        if low in lapses and high in lapses and lapses[low] > lapses[high]:
            raise ValueError(f"env config 'expert_lapses.{low}' = {lapses[low]} exceeds "
                             f"'expert_lapses.{high}' = {lapses[high]}")
    simulation = config.get("simulation_frequency", SIMULATION_FREQUENCY)
    policy = config.get("policy_frequency", POLICY_FREQUENCY)
    if simulation % policy:  # each decision runs a whole number of simulation frames
        raise ValueError(f"env config 'simulation_frequency' = {simulation} must be a multiple of "
                         f"'policy_frequency' = {policy}")


def check_env_section(env: Any, own_keys: tuple[str, ...], command: str) -> None:
    """A command's ``env:`` section: a mapping of env config keys (validated here, before any env is built) that
    does not restate the keys the command sets itself (``own_keys``); :class:`~focalad_rl.config.ConfigError`
    (a ``ValueError``) naming the culprit, so a command's config calls it from ``__post_init__`` as it is."""
    try:
        check_config_type(env)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    clash = sorted(set(env) & set(own_keys))
    if clash:
        raise ConfigError(f"{command}: env.{clash[0]} is set by the {command} section itself "
                          f"({', '.join(own_keys)}), not under env")
    try:
        check_env_config({**default_env_config(), **env})
    except ValueError as err:
        raise ConfigError(f"{command}: env: {err}") from None

