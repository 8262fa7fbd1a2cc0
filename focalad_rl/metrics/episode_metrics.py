"""Closed-loop evaluation: per-episode records and their per-scenario aggregates (Bench2Drive style).

One :class:`EpisodeRecord` per evaluated episode; :func:`closed_loop_table` turns a list of them (or of plain
dicts with the same keys) into the per-scenario table the report prints: failure, collision, off-road and success
rates with 95 % Wilson intervals, route completion, efficiency, comfort, driving score, episode count.

**Failure** is the headline: any ending that is not the time limit or the end of a finite road (a collision,
leaving the road, or any other termination). Counting only collisions hid planners that drive off the road instead;
success = no failure. Rates and scores are fractions in [0, 1]; efficiency is a ratio (1 = as fast as the
surrounding traffic; Bench2Drive prints x100).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from focalad_rl.metrics.intervals import Z_95, wilson_interval

NOMINAL_SCENARIO = "nominal"

#: How an episode ended (``EpisodeRecord.ending``): the time limit; the end of a finite road (a stock env's own
#: termination without a collision, e.g. merge-v0 past its merge); a collision; leaving the road; any other
#: termination. The first two complete the episode.
ENDINGS = ("time_limit", "end_of_road", "collision", "off_road", "terminated")
COMPLETING_ENDINGS = ("time_limit", "end_of_road")


def episode_ending(terminated: bool, crashed: bool, on_road: bool, end_of_road: bool) -> str:
    """How an episode ended (one of :data:`ENDINGS`), from its last step: a collision first; then, for a
    termination, the end of a finite road (a stock env's own ending without a collision), leaving the road, or any
    other; an episode not terminated ended at its time limit."""
    if crashed:
        return "collision"
    if not terminated:
        return "time_limit"
    if end_of_road:
        return "end_of_road"
    return "off_road" if not on_road else "terminated"


#: Multiplicative driving-score penalty per infraction instance. Collision and traffic-rule values are CARLA
#: leaderboard's; "off_road" is our choice (treated like a collision with the static layout, 0.65), since
#: highway-env has no route-deviation rule. Pass your own mapping to change or extend them.
INFRACTION_PENALTIES: dict[str, float] = {
    "collision_pedestrian": 0.50,
    "collision_vehicle": 0.60,
    "collision_static": 0.65,
    "off_road": 0.65,
    "red_light": 0.70,
    "stop_sign": 0.80,
}


@dataclass(frozen=True)
class EpisodeRecord:
    """What one closed-loop episode contributes to the metrics.

    Attributes:
        scenario: scenario type name (``focalad_rl.scene.SCENARIOS``), e.g. "nominal", "cut-in".
        seed: the episode's environment seed.
        collided: the ego collided with a vehicle at least once.
        progress_m: distance the ego travelled along its route / road, metres.
        route_m: the reference distance, metres: the route length, or the distance an expert drove in the same
            episode (then route completion reads "fraction of the expert's progress").
        mean_speed: the ego's mean speed over the episode, m/s.
        traffic_speed: the mean speed of the surrounding vehicles over the episode, m/s.
        comfort_fraction: share of time steps inside the comfort thresholds, in [0, 1]
            (:func:`focalad_rl.metrics.comfort.comfort_fraction`).
        off_road: the ego left the drivable road.
        completed: the episode ran to its time limit / route end; ``False`` for any other ending (a collision,
            leaving the road, another termination); ``None`` means "not ended by a collision or leaving the road"
            (for records that predate the field).
        infractions: further infraction counts by name (keys of :data:`INFRACTION_PENALTIES`), added to the
            vehicle collision and off-road infraction implied by ``collided`` / ``off_road``.
        episode: episode index within the evaluation, -1 if unknown.
        ending: how the episode ended, one of :data:`ENDINGS`; ``None`` for records that predate the field.
        reward: the env's (our) reward summed over the episode's decisions; ``None`` when not recorded.
        stock_reward: highway-env's own reward summed over the decisions, on a stock env
            (``envs/stock.py``); ``None`` elsewhere.
        extra: any other keys of a record dict, kept untouched.
    """

    scenario: str
    seed: int
    collided: bool
    progress_m: float
    route_m: float
    mean_speed: float
    traffic_speed: float
    comfort_fraction: float
    off_road: bool = False
    completed: bool | None = None
    infractions: Mapping[str, int] = field(default_factory=dict)
    episode: int = -1
    ending: str | None = None
    reward: float | None = None
    stock_reward: float | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.ending is not None and self.ending not in ENDINGS:
            raise ValueError(f"episode record ending '{self.ending}' is not one of {', '.join(ENDINGS)}")

    @classmethod
    def from_dict(cls, record: Mapping[str, Any]) -> EpisodeRecord:
        """Build from a dict; keys that are not fields go to ``extra``; a missing required key raises KeyError."""
        names = {f.name for f in fields(cls)} - {"extra"}
        known = {k: v for k, v in record.items() if k in names}
        extra = {**record.get("extra", {}), **{k: v for k, v in record.items() if k not in names | {"extra"}}}
        missing = [f.name for f in fields(cls) if f.name not in known and f.name not in _OPTIONAL_FIELDS]
        if missing:
            raise KeyError(f"episode record lacks {missing}; has {sorted(record)}")
        return cls(**known, extra=extra)

    @property
    def is_completed(self) -> bool:
        return (not self.collided and not self.off_road) if self.completed is None else bool(self.completed)

    @property
    def failure(self) -> bool:
        """Any ending that is not the time limit or the end of the road: a collision, leaving the road, or another
        termination (``completed`` says which endings complete: :data:`COMPLETING_ENDINGS`)."""
        return not self.is_completed or self.collided or self.off_road

    @property
    def success(self) -> bool:
        """No failure: ran to the time limit without a collision and without leaving the road."""
        return not self.failure

    @property
    def route_completion(self) -> float:
        return route_completion(self.progress_m, self.route_m)

    @property
    def efficiency(self) -> float:
        return efficiency(self.mean_speed, self.traffic_speed)

    def infraction_counts(self) -> dict[str, int]:
        counts = dict(self.infractions)
        counts["collision_vehicle"] = counts.get("collision_vehicle", 0) + int(self.collided)
        counts["off_road"] = counts.get("off_road", 0) + int(self.off_road)
        return counts

    def driving_score(self, penalties: Mapping[str, float] = INFRACTION_PENALTIES) -> float:
        return driving_score(self.route_completion, self.infraction_counts(), penalties)


_OPTIONAL_FIELDS = {"off_road", "completed", "infractions", "episode", "ending", "reward", "stock_reward", "extra"}


def route_completion(progress_m: float, route_m: float) -> float:
    """Travelled over reference distance, clipped to [0, 1]; nan if the reference is not positive."""
    if not route_m > 0:
        return float("nan")
    return float(min(max(progress_m / route_m, 0.0), 1.0))


def efficiency(mean_speed: float, traffic_speed: float) -> float:
    """Ego mean speed over surrounding traffic's mean speed (Bench2Drive); nan when the traffic stands still."""
    return float(mean_speed / traffic_speed) if traffic_speed > 0 else float("nan")


def driving_score(route_completion: float, infractions: Mapping[str, int],
                  penalties: Mapping[str, float] = INFRACTION_PENALTIES) -> float:
    """CARLA-leaderboard driving score: route completion x prod(penalty ** count), in [0, 1].

    Args:
        route_completion: fraction in [0, 1].
        infractions: count per infraction name; every name with a nonzero count must be in ``penalties``.
        penalties: multiplicative penalty per instance, in (0, 1].
    """
    unknown = [name for name, count in infractions.items() if count and name not in penalties]
    if unknown:
        raise KeyError(f"no penalty for infractions {unknown}; known: {sorted(penalties)}")
    factor = math.prod(penalties[name] ** count for name, count in infractions.items() if count)
    return float(route_completion * factor)


def rate_with_interval(events: int, n: int, z: float = Z_95) -> dict[str, Any]:
    """``{"rate", "ci": [low, high], "events", "n"}`` with a Wilson interval; rate is nan when n = 0."""
    low, high = wilson_interval(events, n, z)
    return {"rate": events / n if n else float("nan"), "ci": [low, high], "events": int(events), "n": int(n)}


def collision_increase_factor(adversarial_rate: float, nominal_rate: float) -> float:
    """Adversarial over nominal collision rate (the paper's Fig. IncreaseRate).

    With a zero nominal rate the ratio is undefined: ``inf`` if the adversarial rate is positive, ``nan`` if it
    is zero too (no collisions anywhere, nothing to compare).
    """
    if nominal_rate > 0:
        return float(adversarial_rate / nominal_rate)
    return float("inf") if adversarial_rate > 0 else float("nan")


def scenario_abilities(records: Iterable[EpisodeRecord | Mapping[str, Any]],
                       exclude: Iterable[str] = (NOMINAL_SCENARIO,)) -> dict[str, float]:
    """Bench2Drive-style ability: success rate per scenario type, plus ``"mean"`` over those scenarios.

    Args:
        records: episode records or dicts.
        exclude: scenarios left out (by default the nominal one, which tests no particular ability).
    """
    groups = _by_scenario(as_records(records))
    skip = set(exclude)
    out = {name: float(np.mean([r.success for r in group])) for name, group in groups.items() if name not in skip}
    out["mean"] = float(np.mean(list(out.values()))) if out else float("nan")
    return out


def closed_loop_summary(records: Iterable[EpisodeRecord | Mapping[str, Any]],
                        penalties: Mapping[str, float] = INFRACTION_PENALTIES, z: float = Z_95) -> dict[str, Any]:
    """Aggregates of one group of episodes.

    Returns:
        ``{"n", "failure", "collision", "off_road", "success"`` (each :func:`rate_with_interval`),
        ``"route_completion", "progress_m", "efficiency", "comfort", "driving_score"}``; the last five are episode
        means (nan-skipping; nan if no episode has a value). failure ⊇ collision ∪ off_road; success = 1 − failure.
        Where some records carry them: ``"endings"`` (count per :data:`ENDINGS` name, over the records that say),
        ``"reward"`` and ``"stock_reward"`` (episode means over the records that have one: our reward, and
        highway-env's own on a stock env).
    """
    group = as_records(records)
    n = len(group)
    return {"n": n,
            "failure": rate_with_interval(sum(r.failure for r in group), n, z),
            "collision": rate_with_interval(sum(r.collided for r in group), n, z),
            "off_road": rate_with_interval(sum(r.off_road for r in group), n, z),
            "success": rate_with_interval(sum(r.success for r in group), n, z),
            "route_completion": _mean(r.route_completion for r in group),
            "progress_m": _mean(r.progress_m for r in group),
            "efficiency": _mean(r.efficiency for r in group),
            "comfort": _mean(r.comfort_fraction for r in group),
            "driving_score": _mean(r.driving_score(penalties) for r in group),
            **_optional_means(group)}


def _optional_means(group: list[EpisodeRecord]) -> dict[str, Any]:
    """The summary keys only some records can fill: ending counts, mean reward, mean stock reward."""
    out: dict[str, Any] = {}
    endings = [r.ending for r in group if r.ending is not None]
    if endings:
        out["endings"] = {name: endings.count(name) for name in ENDINGS if name in endings}
    for key in ("reward", "stock_reward"):
        values = [getattr(r, key) for r in group if getattr(r, key) is not None]
        if values:
            out[key] = _mean(values)
    return out


def closed_loop_table(records: Iterable[EpisodeRecord | Mapping[str, Any]],
                      penalties: Mapping[str, float] = INFRACTION_PENALTIES, z: float = Z_95,
                      nominal: str = NOMINAL_SCENARIO) -> dict[str, Any]:
    """The per-scenario closed-loop table, JSON-able (nan / inf become ``None``).

    Returns:
        ``{"scenarios": {name: closed_loop_summary, ...}`` (sorted by name), ``"adversarial"`` (all non-nominal
        episodes pooled), ``"all"``, ``"abilities"`` (:func:`scenario_abilities`), ``"collision_increase_factor"``
        (adversarial / nominal collision rate, ``None`` when undefined), ``"failure_increase_factor"`` (the same
        for the failure rate)}.
    """
    group = as_records(records)
    by_scenario = _by_scenario(group)
    adversarial = [r for r in group if r.scenario != nominal]
    nominal_group = by_scenario.get(nominal, [])
    factor = failure_factor = float("nan")
    if adversarial and nominal_group:
        factor = collision_increase_factor(np.mean([r.collided for r in adversarial]),
                                           np.mean([r.collided for r in nominal_group]))
        failure_factor = collision_increase_factor(np.mean([r.failure for r in adversarial]),
                                                   np.mean([r.failure for r in nominal_group]))
    table = {"scenarios": {name: closed_loop_summary(by_scenario[name], penalties, z) for name in sorted(by_scenario)},
             "adversarial": closed_loop_summary(adversarial, penalties, z),
             "all": closed_loop_summary(group, penalties, z),
             "abilities": scenario_abilities(group, exclude=(nominal,)),
             "collision_increase_factor": factor,
             "failure_increase_factor": failure_factor}
    return json_safe(table)


def as_records(records: Iterable[EpisodeRecord | Mapping[str, Any]]) -> list[EpisodeRecord]:
    """Records as :class:`EpisodeRecord` (dicts read with :meth:`EpisodeRecord.from_dict`)."""
    return [r if isinstance(r, EpisodeRecord) else EpisodeRecord.from_dict(r) for r in records]


def _by_scenario(records: list[EpisodeRecord]) -> dict[str, list[EpisodeRecord]]:
    groups: dict[str, list[EpisodeRecord]] = {}
    for r in records:
        groups.setdefault(r.scenario, []).append(r)
    return groups


def _mean(values: Iterable[float]) -> float:
    finite = [float(v) for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else float("nan")


def json_safe(value: Any) -> Any:
    """``value`` with nan / inf floats as ``None`` and numpy scalars as Python ones, in nested dicts and lists."""
    # json.dumps writes NaN/Infinity, which strict JSON readers (browsers) reject
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def count_lane_changes(lane_ids: Sequence[Any]) -> int:
    """How many times the lane id changes between successive decisions (``lane_ids``: one per decision, the
    first before the first action): a move across two lanes between two decisions counts 1."""
    return int(sum(a != b for a, b in itertools.pairwise(lane_ids)))
