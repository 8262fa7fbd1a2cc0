"""Scenario-suite parameters: defaults, allowed ranges, and the one-line errors for bad values.

highway-env configures environments with plain dicts; this module is the schema for the keys our suite adds
(and the highway-env keys it constrains). :func:`check_env_config` raises ``ValueError`` naming the key, the
value and the allowed range, so a typo never silently falls back to a default.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from focalad_rl.scene import POLICY_FREQUENCY, SIMULATION_FREQUENCY


@dataclass(frozen=True)
class Spec:
    """Allowed values of one config key: a numeric range, a choice set, or a bool/str/dict type."""

    default: Any
    low: float | None = None
    high: float | None = None
    choices: tuple | None = None
    doc: str = ""

    def check(self, key: str, value: Any) -> None:
        if self.choices is not None:
            if value not in self.choices:
                raise ValueError(f"env config '{key}' = {value!r} is not one of {list(self.choices)}")
            return
        if isinstance(self.default, bool):
            if not isinstance(value, bool):
                # ValueError, not TypeError: every bad env config raises the one documented type
                raise ValueError(f"env config '{key}' expects true/false, got {value!r}")  # noqa: TRY004
            return
        if isinstance(self.default, (int, float)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"env config '{key}' expects a finite number, got {value!r}")
            if isinstance(self.default, int) and not isinstance(self.default, bool) and int(value) != value:
                raise ValueError(f"env config '{key}' expects an integer, got {value!r}")
            if (self.low is not None and value < self.low) or (self.high is not None and value > self.high):
                raise ValueError(f"env config '{key}' = {value!r} is out of range [{self.low}, {self.high}]")


#: Reward weights (see envs/rewards.py for what each term measures and why the defaults).
REWARD_SPECS: dict[str, Spec] = {
    "progress": Spec(1.0, 0.0, 100.0, doc="weight of forward speed / reward_speed, clipped to [0, 1]"),
    "lane_centre": Spec(0.1, 0.0, 100.0, doc="weight of closeness to the lane centre, in [0, 1]"),
    "collision": Spec(10.0, 0.0, 1e4, doc="penalty subtracted once on collision (the episode ends)"),
    "offroad": Spec(10.0, 0.0, 1e4, doc="penalty subtracted once on leaving the road (the episode ends)"),
    "ttc": Spec(0.0, 0.0, 100.0, doc="weight of the time-to-collision penalty max(0, 1 - ttc/ttc_threshold)"),
    "jerk": Spec(0.0, 0.0, 100.0, doc="weight of the comfort penalty |jerk| / jerk_scale, clipped to 1"),
    "reward_speed": Spec(30.0, 1.0, 60.0, doc="speed (m/s) that earns the full progress reward"),
    "ttc_threshold": Spec(3.0, 0.1, 20.0, doc="TTC (s) below which the ttc penalty starts"),
    "jerk_scale": Spec(10.0, 0.1, 100.0, doc="jerk (m/s^3) that costs the full jerk penalty"),
}

NOISE_SPECS: dict[str, Spec] = {
    "enabled": Spec(False, doc="add detection noise to the observed agents"),
    "position_std": Spec(0.3, 0.0, 10.0, doc="m"),
    "heading_std": Spec(0.03, 0.0, 1.0, doc="rad"),
    "velocity_std": Spec(0.3, 0.0, 10.0, doc="m/s"),
    "miss_probability": Spec(0.05, 0.0, 1.0, doc="chance an agent is missing from a frame"),
    "false_positives": Spec(0.0, 0.0, 16.0, doc="expected ghost agents per frame (Poisson rate)"),
}

ENV_SPECS: dict[str, Spec] = {
    "lanes_count": Spec(4, 2, 5, doc="main-road lanes"),
    "traffic_count": Spec(12, 0, 30, doc="background vehicles kept in the window around the ego"),
    "window_ahead": Spec(120.0, 30.0, 400.0, doc="m of traffic simulated ahead of the ego"),
    "window_behind": Spec(60.0, 20.0, 400.0, doc="m of traffic simulated behind the ego"),
    "duration": Spec(15.0, 1.0, 300.0, doc="s of an episode (after warm-up)"),
    "warmup": Spec(1.5, 1.5, 10.0, doc="s simulated before the first decision, to fill the history"),
    "ego_speed": Spec(25.0, 5.0, 35.0, doc="initial ego speed, m/s"),
    "speed_limit": Spec(30.0, 10.0, 40.0, doc="m/s"),
    "difficulty": Spec(0.5, 0.0, 1.0, doc="0 = mild adversary, 1 = the hardest within the ranges"),
    "ego_driver": Spec("policy", choices=("policy", "expert"),
                       doc="'policy' executes the action; 'expert' lets the privileged expert drive"),
    "fast_simulation": Spec(True, doc="use the exact fast road/vehicle layer (envs/fast/)"),
    "simulation_frequency": Spec(SIMULATION_FREQUENCY, 1, 100, doc="Hz"),
    "policy_frequency": Spec(POLICY_FREQUENCY, 1, 10, doc="Hz; the scene history assumes 2 Hz"),
    "adversarial_probability": Spec(1.0, 0.0, 1.0, doc="mixture only: share of adversarial episodes"),
    "offroad_terminal": Spec(True, doc="end the episode when the ego leaves the road"),
}

#: Expert lapses (DART-style perturbations for data collection; ``ego_driver: expert`` only). During a lapse the
#: expert holds one acceleration and its lane, ignoring every leader; afterwards it recovers from wherever that
#: left it. The data builder drops samples whose 3 s ego future overlaps a lapse, so the planner learns only the
#: recovery, from states its own mistakes lead to (a closing gap after its history said "keep accelerating").
LAPSE_SPECS: dict[str, Spec] = {
    "rate": Spec(0.0, 0.0, 2.0, doc="lapses started per second of driving (0 = off)"),
    # long and hard enough to reach the states a copycat planner drives into: too fast, gap closing
    "min_duration": Spec(1.5, 0.5, 10.0, doc="s, rounded to decision steps"),
    "max_duration": Spec(5.0, 0.5, 10.0, doc="s, rounded to decision steps"),
    "min_acceleration": Spec(0.5, -5.0, 5.0, doc="m/s² held during a lapse, drawn uniformly"),
    "max_acceleration": Spec(2.5, -5.0, 5.0, doc="m/s²"),
}

#: Mined adversaries for training (``focalad/adversarial-v0`` only; envs/adversary_pool.py): a share of the
#: mixture's adversarial episodes replays entries of a pool file that the trainer refreshes.
POOL_SPECS: dict[str, Spec] = {
    "file": Spec("", doc="pool file (JSON) re-read when it changes; empty = no pool"),
    "share": Spec(0.0, 0.0, 1.0, doc="share of the adversarial episodes drawn from the pool (nominal share kept)"),
}

#: Keys holding dicts, checked key by key against their own specs.
NESTED_SPECS = {"reward": REWARD_SPECS, "detection_noise": NOISE_SPECS, "expert_lapses": LAPSE_SPECS,
                "adversary_pool": POOL_SPECS}
#: highway-env's own keys we accept untouched (rendering, etc.).
PASSTHROUGH = {"observation", "action", "screen_width", "screen_height", "centering_position", "scaling",
               "show_trajectories", "render_agent", "offscreen_rendering", "manual_control",
               "real_time_rendering", "other_vehicles_type", "neighbour_vehicles_connected_lanes",
               "scenario_weights", "adversary", "curriculum"}


def default_env_config() -> dict[str, Any]:
    config = {k: s.default for k, s in ENV_SPECS.items()}
    for key, specs in NESTED_SPECS.items():
        config[key] = {k: s.default for k, s in specs.items()}
    return config


def check_config_type(config: Any) -> None:
    """``gym.make(..., config=X)``: X must be a mapping of keys (or ``None``); raise a one-line ``ValueError``."""
    if config is not None and not isinstance(config, Mapping):
        raise ValueError(f"env config must be a dict of keys (e.g. {{'difficulty': 0.7}}), got "
                         f"{type(config).__name__} {config!r}"[:200])


def check_env_config(config: dict[str, Any], extra_keys: set[str] = frozenset()) -> None:
    """Validate a full env config; raise ``ValueError`` naming the first bad key."""
    check_config_type(config)
    for key, value in config.items():
        if key in ENV_SPECS:
            ENV_SPECS[key].check(key, value)
        elif key in NESTED_SPECS:
            if not isinstance(value, dict):
                raise ValueError(f"env config '{key}' must be a dict, got {value!r}")
            specs = NESTED_SPECS[key]
            for sub, sub_value in value.items():
                if sub not in specs:
                    raise ValueError(f"env config '{key}.{sub}' is unknown (known: {', '.join(specs)})")
                specs[sub].check(f"{key}.{sub}", sub_value)
        elif key not in PASSTHROUGH and key not in extra_keys:
            raise ValueError(f"env config '{key}' is unknown (known: {', '.join(sorted(ENV_SPECS))}, "
                             f"{', '.join(sorted(NESTED_SPECS))})")
    pool_file = config.get("adversary_pool", {}).get("file", "")
    if not isinstance(pool_file, str):
        raise ValueError(f"env config 'adversary_pool.file' expects a path string, got {pool_file!r}")  # noqa: TRY004
    lapses = config.get("expert_lapses", {})
    for low, high in (("min_duration", "max_duration"), ("min_acceleration", "max_acceleration")):
        if low in lapses and high in lapses and lapses[low] > lapses[high]:
            raise ValueError(f"env config 'expert_lapses.{low}' = {lapses[low]} exceeds "
                             f"'expert_lapses.{high}' = {lapses[high]}")
    frames = config.get("simulation_frequency", SIMULATION_FREQUENCY) / config.get("policy_frequency",
                                                                                     POLICY_FREQUENCY)
    if frames != int(frames):
        raise ValueError(f"env config 'simulation_frequency' = {config.get('simulation_frequency')} must be a "
                         f"multiple of 'policy_frequency' = {config.get('policy_frequency')}")


def check_env_section(env: Any, own_keys: tuple[str, ...], command: str) -> None:
    """A command's ``env:`` section: a mapping of env config keys (validated here, before any env is built) that
    does not restate the keys the command sets itself (``own_keys``); ``ValueError`` naming the culprit."""
    check_config_type(env)
    clash = sorted(set(env) & set(own_keys))
    if clash:
        raise ValueError(f"{command}: env.{clash[0]} is set by the {command} section itself ({', '.join(own_keys)}),"
                         " not under env")
    try:
        check_env_config({**default_env_config(), **env})
    except ValueError as err:
        raise ValueError(f"{command}: env: {err}") from None

