"""``CollectConfig``: what ``focalad-rl collect`` rolls out and how it stores it.

Three splits, each a fixed list of episodes ``seed_offset + i`` for ``i < episodes``, so a dataset is a pure
function of its config. Episode ``i`` of a split plays ``scenarios[i % len(scenarios)]``. Seed ranges of the
splits must not overlap (checked by :func:`check_collect_config`).

Defaults, sized to finish within 15 minutes on 2 cores with fast simulation (the suite's default): 348 episodes
of 21 s took 216 s with 2 workers on a shared 2-core machine at load ~6 (0.62 s/episode); the 676 below took
342 s (5.8 min wall with start-up) there at load 3-6:

==================  ========  ===========  =========================  ==============================================
split               episodes  seeds        scenarios                  kept
==================  ========  ===========  =========================  ==============================================
nominal-train       512       0..          nominal                    episodes the expert survived (the paper trains
                                                                      on nominal driving only)
nominal-val         64        100000..     nominal                    episodes the expert survived
adversarial-val     100       200000..     the 5 adversarial types    episodes the expert survived (Challenger keeps
                                                                      only solvable scenes)
==================  ========  ===========  =========================  ==============================================

Each split is a :class:`SplitConfig` instance with its own defaults; a YAML file or ``--set`` that gives one
field keeps that split's other defaults (the config loader overlays a section onto the field's default).

``env`` is further env config of every episode, as finetune's env section (checked by the env layer); the keys
collection sets itself (:data:`OWN_ENV_KEYS`) are refused there. The manifest's ``env_config`` records it.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field, fields
from typing import Any

from focalad_rl import scene as S
from focalad_rl.config import ConfigError, param
from focalad_rl.envs.config import check_env_section
from focalad_rl.envs.registry import ADVERSARIAL, SCENARIOS

FUTURE_HORIZON = S.MOTION_STEPS * S.POLICY_DT  # s of agent future every sample needs (6 s)
#: env keys collection sets itself: the expert drives, episode_duration, each split's difficulty and lapse rate
OWN_ENV_KEYS = ("ego_driver", "duration", "difficulty", "expert_lapses")


@dataclass
class SplitConfig:
    """One split: how many episodes, from which seeds, in which scenarios."""

    episodes: int = param(0, low=0, high=100_000, doc="episodes rolled out (before dropping crashed ones)")
    seed_offset: int = param(0, low=0, doc="episode i uses seed seed_offset + i")
    scenarios: list[str] = param(default_factory=lambda: ["nominal"], choices=SCENARIOS,  # noqa: RUF009
                                 doc="episode i plays scenarios[i % len]")
    difficulty: float = param(0.5, low=0.0, high=1.0, doc="adversary difficulty (ignored by nominal)")
    survived_only: bool = param(True, doc="keep only episodes the expert finished without a crash")
    expert_lapse_rate: float = param(0.0, low=0.0, high=2.0,
                                     doc="expert lapses per second (DART-style perturbations, env key "
                                         "expert_lapses); samples whose 3 s ego future overlaps one are dropped")


@dataclass
class CollectConfig:
    """``focalad-rl collect``: splits, episode length, parallelism and shard size."""

    nominal_train: SplitConfig = field(default_factory=lambda: SplitConfig(episodes=512, seed_offset=0))
    nominal_val: SplitConfig = field(default_factory=lambda: SplitConfig(episodes=64, seed_offset=100_000))
    adversarial_val: SplitConfig = field(default_factory=lambda: SplitConfig(
        episodes=100, seed_offset=200_000, scenarios=list(ADVERSARIAL)))
    episode_duration: float = param(21.0, low=FUTURE_HORIZON + S.POLICY_DT, high=300.0,
                                    doc="s per episode; samples come from t <= duration - 6 s so each has its "
                                        "full 6 s future")
    workers: int = param(2, low=1, high=64, doc="rollout processes (1 = in this process)")
    shard_size: int = param(4096, low=1, doc="samples per shard (a shard closes at the episode that fills it)")
    progress: bool = param(True, doc="show a tqdm progress bar on stderr")
    env: dict[str, Any] = param(default_factory=dict,  # noqa: RUF009
                                doc="further env config of every episode (envs/config.py: reward weights, "
                                    "detection_noise, …), as finetune's env section; ego_driver, duration, "
                                    "difficulty and expert_lapses are set by collection")

    def __post_init__(self) -> None:
        # the env layer's validator (ConfigError): a typo fails before any model loads or episode runs
        check_env_section(self.env, OWN_ENV_KEYS, "collect")


def split_configs(config: CollectConfig) -> dict[str, SplitConfig]:
    """Split name (``nominal-train``, ...) → its config, in collection order."""
    return {f.name.replace("_", "-"): getattr(config, f.name) for f in fields(config)
            if isinstance(getattr(config, f.name), SplitConfig)}


SPLITS = ("nominal-train", "nominal-val", "adversarial-val")


def sample_steps(duration: float) -> int:
    """Decision steps per episode that get a sample: t = 0, 0.5, ..., duration - 6 s."""
    return round((duration - FUTURE_HORIZON) / S.POLICY_DT) + 1


def check_collect_config(config: CollectConfig) -> None:
    """Refuse overlapping seed ranges and empty scenario lists (one-line :class:`ConfigError`)."""
    ranges = []
    for name, split in split_configs(config).items():
        if not split.scenarios:
            raise ConfigError(f"collect config: key '{name.replace('-', '_')}.scenarios' must not be empty")
        if split.episodes:
            ranges.append((split.seed_offset, split.seed_offset + split.episodes, name))
    ranges.sort()
    for (lo_a, hi_a, a), (lo_b, hi_b, b) in itertools.pairwise(ranges):
        if lo_b < hi_a:
            raise ConfigError(f"collect config: seeds of '{a}' [{lo_a}, {hi_a}) and '{b}' [{lo_b}, {hi_b}) "
                              "overlap; change a seed_offset")
