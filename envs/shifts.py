"""Shifted conditions: named env-config overrides that no fine-tuning recipe or dataset trained on.

Every recipe (``configs/``) and the expert data train on the suite's defaults (:class:`~focalad_rl.envs.config.
EnvParams`): detection noise off, ``traffic_count`` 12, 4 lanes, the ego starting at 25 m/s. A shift changes one
of those and nothing else, so a planner's failure under a shift, next to its failure on the same seeds without it,
says how much of its robustness transfers. ``focalad-rl evaluate --closed-loop shift`` plays the adversarial suite
under every shift and unshifted; ``shift:<name>`` under one (``focalad_rl.evaluation.closed_loop``).

Suite words: ``shift`` (every shift) or ``shift:<name>`` (one; repeat the word for several). They apply to the
other suites given on the same command line, to the adversarial suite when there are none.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from focalad_rl.envs.config import SECTIONS

#: the suite word: ``shift`` alone is every shift, ``shift:<name>`` one of them
SHIFT_SUITE = "shift"


@dataclass(frozen=True)
class Shift:
    """One shifted condition: ``env`` is merged into every episode's env config (a section key by key)."""

    name: str
    env: Mapping[str, Any]
    doc: str


def _shift(name: str, env: dict[str, Any], doc: str) -> Shift:
    return Shift(name, MappingProxyType(env), doc)


#: name → shift, in the order a table lists them
SHIFTS: Mapping[str, Shift] = MappingProxyType({s.name: s for s in (
    _shift("noise", {"detection_noise": {"enabled": True}},
           "detection noise on at its defaults (envs/config.py DetectionNoiseParams: 0.3 m position, 0.03 rad "
           "heading, 0.3 m/s velocity jitter, 5 % missed detections per agent and frame): only the "
           "observation changes, the simulator's traffic is the same episode; privileged planners (expert, "
           "lookahead-expert, search-expert) read the simulator and drive exactly as unshifted"),
    _shift("dense", {"traffic_count": 24},
           "traffic_count 24 instead of 12: the window (120 m ahead, 60 m behind) saturates near 20 cars on "
           "4 lanes (20 and 24 fill it alike), fewer beside an adversary's clear stretches: 1.3-1.6x the cars "
           "within 60 m of the ego"),
    _shift("lanes3", {"lanes_count": 3}, "3 lanes instead of 4: less room to escape, the traffic packed tighter"),
    _shift("lanes5", {"lanes_count": 5},
           "5 lanes instead of 4 (with merge's ramp the map's 6 lane slots are full)"),
    _shift("speed20", {"ego_speed": 20.0},
           "the ego, its adversaries and the traffic spawned around it start at 20 m/s instead of 25 (the "
           "limit stays 30 m/s)"),
    _shift("speed32", {"ego_speed": 32.0},
           "the ego and its adversaries start at 32 m/s instead of 25, 2 m/s over the 30 m/s limit that stays "
           "(so the route length and the observed limit are the unshifted ones): gaps and closing speeds "
           "scale with it"),
)})


def shift_names(word: str) -> tuple[str, ...] | None:
    """The shifts a suite word names: ``shift`` → all, ``shift:<name>`` → that one; None for any other word.

    Raises:
        ValueError: one line naming the known shifts, for ``shift:<unknown>``.
    """
    head, sep, name = word.partition(":")
    if head != SHIFT_SUITE:
        return None
    if not sep:
        return tuple(SHIFTS)
    if name not in SHIFTS:
        raise ValueError(f"unknown shift '{name}' in '{word}' (known: {', '.join(SHIFTS)}; or '{SHIFT_SUITE}' "
                         "for all of them)")
    return (name,)


def split_shifts(suites: Sequence[str]) -> tuple[list[str], list[str]]:
    """(the suites that are not shift words, the shifts named, in :data:`SHIFTS` order, without repeats)."""
    base, named = [], set()
    for word in suites:
        names = shift_names(word)
        if names is None:
            base.append(word)
        else:
            named.update(names)
    return base, [name for name in SHIFTS if name in named]


def check_shift_env(env: Mapping[str, Any], shifts: Sequence[str]) -> None:
    """A command's env section must leave the keys a played shift changes alone, else that shift would change
    nothing (or the unshifted reference would not be the trained condition); ValueError, one line."""
    for name in shifts:
        for key, value in SHIFTS[name].env.items():
            sub = sorted(set(value) & set(env.get(key) or {})) if key in SECTIONS else []
            if key in env and (key not in SECTIONS or sub):
                culprit = f"{key}.{sub[0]}" if sub else key
                raise ValueError(f"env.{culprit} is what shift '{name}' changes: drop it from the env section, "
                                 "or play the suites without that shift")


def shifted_env(env: Mapping[str, Any], shift: str) -> dict[str, Any]:
    """``env`` with shift ``shift``'s keys merged in (a section key by key); ``shift`` "" is no shift."""
    out = dict(env)
    for key, value in (SHIFTS[shift].env.items() if shift else ()):
        out[key] = {**out.get(key, {}), **value} if key in SECTIONS else value
    return out
