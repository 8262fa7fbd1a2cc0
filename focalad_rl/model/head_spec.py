"""HeadSpec: every option of the PPO policy head around FocalAD, and which parts of FocalAD learn, in one object.

The spec travels whole: the ``ppo.head`` config section is a HeadSpec, ``make_actor_critic`` and
:class:`~focalad_rl.model.refinement.PlanRefinement` take it, a fine-tuned checkpoint stores it in
``meta.head`` and :func:`focalad_rl.checkpoint.load_refinement` rebuilds the head from it. Checkpoints written
before the spec existed carry ``meta.refinement`` (dims, plan_modes, hidden_dim and the flags that were on);
:meth:`HeadSpec.from_meta` reads both.

    spec = HeadSpec(lane_change=True, train=["head", "planner", "elai"])
    head = PlanRefinement(model.feature_dim, model.config.plan_modes, spec, model.config.top_k)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from focalad_rl.config import ConfigError, load_config_dict, param

#: what each refinement dimension means and its range (units: m/s², m)
REFINEMENT_BOUNDS: dict[str, tuple[float, float]] = {"acceleration": (-12.0, 3.0), "lateral_offset": (-4.0, 4.0)}
REFINEMENT_DIMS = tuple(REFINEMENT_BOUNDS)
#: the parts of the actor that PPO can train: the policy head and FocalAD's three stages (``all``: every one)
TRAINABLE_PARTS = ("head", "encoder", "elai", "planner")
ALL_PARTS = "all"
#: the backbone parts, in FocalAD's order (attribute names of :class:`focalad_rl.model.FocalAD`)
BACKBONE_PARTS = TRAINABLE_PARTS[1:]
#: what the policy's density is over (see HeadSpec.action)
ACTION_SPACES = ("refinement", "executed")


@dataclass
class HeadSpec:
    """The PPO head: what it refines of the executed plan, what it reads, and which parts of the network learn."""

    refinement: list[str] = param(default_factory=lambda: ["acceleration"], choices=REFINEMENT_DIMS,  # noqa: RUF009
                                  doc="what the head refines of the executed plan: acceleration (m/s²) and/or "
                                      "lateral_offset (m)")
    acceleration_std: float = param(1.0, low=1e-3, high=10.0,
                                    doc="initial σ of the acceleration refinement, m/s²: a gentle brake or push")
    lateral_std: float = param(0.2, low=1e-3, high=5.0,
                               doc="initial σ of the lateral offset, m (a twentieth of a lane over 3 s)")
    hidden_dim: int = param(128, low=8, high=4096, doc="width of the head's two tanh layers")
    lane_change: bool = param(False, doc="also choose keep / left / right lane each decision (a one-lane shift "
                                        "blended in over 2 s; lanes absent from the map, or ending sooner than the "
                                        "ego's own (a ramp), get no probability)")
    lane_change_logit: float = param(-3.0, low=-20.0, high=0.0,
                                     doc="initial logit of a lane change against keep's 0 (-3: about 4.5% each)")
    gap_features: bool = param(False, doc="hand-built reading: the gaps ahead and behind in the ego's and the next "
                                          "lanes (lane_relation.side_lane_gaps)")
    cut_in_features: bool = param(False, doc="hand-built reading: whether the nearest next-lane cars drift into the "
                                             "ego lane (lane_relation.side_lane_cut_ins)")
    reach_features: bool = param(False, doc="hand-built reading: which lanes exist beside the ego and how far ahead "
                                            "each goes (refinement.lane_reach)")
    agent_tokens: bool = param(False, doc="also read ELAI's top-k agents one by one (their enhanced features h^N, "
                                          "best first, and which picks are real), not only their α-weighted sum: "
                                          "FocalAD's own output, so still scene-only")
    agent_motion: bool = param(False, doc="also read the top-k agents' most likely predicted motion over the plan's "
                                          "3 s (FocalAD's motion head, ego frame, m / PLAN_SCALE), best first, and "
                                          "which picks are real: where each focal agent will be beside the plan; "
                                          "FocalAD's own output, so still scene-only")
    learned_gaps: bool = param(False, doc="learned reading: a small net beside the head predicts the gaps ahead and "
                                          "behind in the ego's and the next lanes (what gap_features reads) from "
                                          "FocalAD's outputs alone, regressed on the true gaps of the training "
                                          "batch (ppo.gap_coeff); the head reads the prediction: scene-only")
    lane_query: bool = param(False, doc="with learned_gaps: the gap reading looks at every agent FocalAD encodes, "
                                        "not at the head's inputs: one learned query per lane and side attends over "
                                        "all present agents' features (ELAI's h^N) and their likeliest positions at "
                                        "0.5 s and 1 s (model.lane_query.LaneQuery); still scene-only")
    lane_safety: bool = param(False, doc="hand-written rule: with lane_change, mask a change into a lane whose "
                                         "nearest car ahead or behind is closer than 5 m plus 1 s / 2 s of its "
                                         "closing speed (refinement.safe_lanes; of the predicted gaps with "
                                         "learned_gaps)")
    action: str = param("refinement", choices=ACTION_SPACES,
                        doc="what the policy's density scores: refinement (the head's acceleration / offset of a "
                            "fixed plan: exact only while the backbone is frozen) or executed (waypoints 0-1 "
                            "themselves, ExecutedSegmentDistribution: exact under any weights, needed when "
                            "FocalAD learns)")
    segment_std: float = param(0.05, low=1e-3, high=1.0,
                               doc="m: isotropic exploration σ of the executed segment (action: executed), beside "
                                   "the refinement's; keeps its covariance full rank")
    train: list[str] = param(default_factory=lambda: ["head"], choices=(*TRAINABLE_PARTS, ALL_PARTS),  # noqa: RUF009
                             doc="which parts learn: head (the refinement head), encoder, elai, planner, or all; "
                                 "the rest stay at the pretrained weights")

    def __post_init__(self) -> None:
        if not self.refinement or len(set(self.refinement)) != len(self.refinement):
            raise ConfigError(f"head: refinement={self.refinement} must name distinct dimensions of "
                              f"{', '.join(REFINEMENT_DIMS)}")
        if self.lane_safety and not self.lane_change:
            raise ConfigError("head: lane_safety=true masks lane changes, so it needs lane_change=true")
        if self.learned_gaps and self.gap_features:
            raise ConfigError("head: learned_gaps=true predicts the gaps that gap_features=true reads: choose one")
        if self.lane_query and not self.learned_gaps:
            raise ConfigError("head: lane_query=true is a way to read the learned gaps, so it needs learned_gaps=true")
        if not self.train or len(set(self.train)) != len(self.train):
            raise ConfigError(f"head: train={self.train} must name distinct parts of "
                              f"{', '.join((*TRAINABLE_PARTS, ALL_PARTS))}")
        if ALL_PARTS in self.train and len(self.train) > 1:
            raise ConfigError(f"head: train={self.train}: '{ALL_PARTS}' already names every part")
        if self.trained_backbone_parts() and self.action != "executed":
            raise ConfigError(f"head: train={self.train} lets FocalAD's plan move, so a refinement of it no longer "
                              "names what is executed: set action=executed")

    @property
    def dims(self) -> tuple[str, ...]:
        """The refinement dimensions as a tuple, in order."""
        return tuple(self.refinement)

    def init_std(self) -> list[float]:
        """Initial σ per refinement dimension, in ``refinement`` order."""
        return [self.acceleration_std if d == "acceleration" else self.lateral_std for d in self.refinement]

    def trained_parts(self) -> tuple[str, ...]:
        """The parts that learn, ``all`` expanded, in :data:`TRAINABLE_PARTS` order."""
        chosen = TRAINABLE_PARTS if ALL_PARTS in self.train else self.train
        return tuple(part for part in TRAINABLE_PARTS if part in chosen)

    def trained_backbone_parts(self) -> tuple[str, ...]:
        """The FocalAD parts that learn (empty: the backbone is frozen and its outputs can be cached)."""
        return tuple(part for part in self.trained_parts() if part in BACKBONE_PARTS)

    def scene_only(self) -> bool:
        """True when the head reads nothing but FocalAD's outputs (no hand-built reading, no hand-written mask;
        ``learned_gaps`` is a prediction from those outputs, its true gaps only a training target)."""
        return not (self.gap_features or self.cut_in_features or self.reach_features or self.lane_safety)

    def architecture(self) -> dict[str, Any]:
        """What fixes the head's weights' shapes and meaning (not the initial σ, not which parts train)."""
        return {k: v for k, v in self.to_dict().items()
                if k not in ("acceleration_std", "lateral_std", "segment_std", "train")}

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_meta(cls, meta: dict[str, Any], source: str = "checkpoint") -> HeadSpec:
        """The spec a checkpoint's ``meta`` stores: ``meta.head`` (whole), or the older ``meta.refinement``."""
        if isinstance(meta.get("head"), dict):
            return load_config_dict(cls, meta["head"], source=f"{source} meta.head")
        legacy = meta.get("refinement")
        if not isinstance(legacy, dict) or "dims" not in legacy:
            raise ConfigError(f"{source}: stores a refinement head but no meta.head (or older meta.refinement) spec")
        known = {f.name for f in dataclasses.fields(cls)}
        data = {k: v for k, v in legacy.items() if k in known}
        data["refinement"] = list(legacy["dims"])
        return load_config_dict(cls, data, source=f"{source} meta.refinement")
