"""The scenario registry: which scenarios the suite has, and every table that names them.

A scenario is one file in ``envs/scenarios/`` (its adversary parameter ranges, scripted vehicles, setup, env class
and report label); ``envs/scenarios/__init__.py`` registers each with one :func:`register` line, which also
registers its gymnasium id ``focalad/<name>-v0``. Everything that lists scenarios reads the tables here, so a new
scenario reaches every one of them: :data:`SCENARIOS` (registration order), :data:`ADVERSARIAL` (the
closed-loop ``adversarial`` suite, the mixture's types, the mining and pool defaults), :data:`PARAMS` (mining,
mined-file and pool checks), :data:`LABELS` (the report's multi-ability columns), :data:`SUITE_IDS` and
:data:`ENV_CLASSES`. The tables are live read-only views: a module that imported one before a registration
sees the registered scenario too.

``focalad_rl.scene.SCENARIOS`` is the scene contract's half: ``meta["scenario"]`` of a stored sample is an index
into this registration order, so the contract fixes the names (and codes) of the shipped scenarios, which must
be registered first and in that order (:func:`register` and :func:`check_contract` refuse anything else); a new
scenario takes the next code.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym

from focalad_rl import scene as S


@dataclass(frozen=True, eq=False)
class Scenario:
    """One scenario type: what sets up an episode of it.

    Attributes:
        name: registry key, gym id stem (``focalad/<name>-v0``), the name logs and mined files store.
        label: what the scenario tests (the report's multi-ability column), e.g. "yield to a cut-in".
        ego_lane: ``(env, rng) -> int``, the main lane the ego starts in.
        place: ``(env, params, rng) -> (principal adversary or None, keep_clear)``: adds the scripted vehicles
            (``env.add_scripted``) once the ego is on the road; keep_clear lists ``(lane, x_from, x_to)`` stretches
            (world m) the background traffic leaves empty.
        params: adversary parameter name → :class:`~focalad_rl.envs.adversaries.ParamRange`, drawn per episode
            (``envs/adversaries.py``); empty for a scenario without an adversary (it then draws none).
        ramp: ``(env, params) -> Ramp``, the on-ramp to build, or None for the plain straight road.
    """

    name: str
    label: str
    ego_lane: Callable
    place: Callable
    params: Mapping[str, Any] = field(default_factory=dict)
    ramp: Callable | None = None

    @property
    def adversarial(self) -> bool:
        return bool(self.params)


_ENVS: dict[str, type] = {}  # scenario name -> its env class, in registration order
_MIXTURE: dict[str, type] = {}  # S.MIXTURE -> the mixture's env class, once registered


class _Names(Sequence):
    """A live, read-only sequence of names computed from the registry on every use."""

    def __init__(self, read: Callable[[], tuple[str, ...]]) -> None:
        self._read = read

    def __getitem__(self, index):
        return self._read()[index]

    def __len__(self) -> int:
        return len(self._read())

    def __eq__(self, other) -> bool:
        return isinstance(other, Sequence) and not isinstance(other, str) and tuple(self) == tuple(other)

    __hash__ = None

    def __repr__(self) -> str:
        return repr(self._read())


class _Table(Mapping):
    """A live, read-only mapping computed from the registry on every use."""

    def __init__(self, read: Callable[[], dict]) -> None:
        self._read = read

    def __getitem__(self, key):
        return self._read()[key]

    def __iter__(self) -> Iterator:
        return iter(self._read())

    def __len__(self) -> int:
        return len(self._read())

    def __repr__(self) -> str:
        return repr(self._read())


def _scenario(name: str) -> Scenario:
    return _ENVS[name].SCENARIO


#: every registered scenario name, in registration order (``meta["scenario"]`` codes)
SCENARIOS = _Names(lambda: tuple(_ENVS))
#: the scenarios with an adversary, in registration order: the closed-loop ``adversarial`` suite
ADVERSARIAL = _Names(lambda: tuple(n for n in _ENVS if _scenario(n).adversarial))
#: adversarial scenario → its parameter ranges (name → ParamRange)
PARAMS = _Table(lambda: {n: _scenario(n).params for n in _ENVS if _scenario(n).adversarial})
#: scenario → what it tests (the report's multi-ability column names)
LABELS = _Table(lambda: {n: _scenario(n).label for n in _ENVS})
#: every registered gymnasium id, the mixture last
SUITE_IDS = _Names(lambda: (*(S.env_id(n) for n in _ENVS), *(S.env_id(n) for n in _MIXTURE)))
#: gymnasium id → env class, the mixture last
ENV_CLASSES = _Table(lambda: {S.env_id(n): cls for n, cls in (*_ENVS.items(), *_MIXTURE.items())})


def get(name: str) -> Scenario:
    """The registered scenario ``name``; one-line ``ValueError`` naming the known ones otherwise."""
    if name not in _ENVS:
        raise ValueError(f"unknown scenario '{name}' (known: {', '.join(_ENVS)})")
    return _scenario(name)


def _gym_register(name: str, env_class: type) -> None:
    env_id = S.env_id(name)
    if env_id not in gym.registry:
        gym.register(id=env_id, entry_point=f"{env_class.__module__}:{env_class.__qualname__}")


def register(env_class: type) -> None:
    """Add the scenario of ``env_class`` (its ``SCENARIO``, a :class:`Scenario`) and register ``focalad/<name>-v0``.

    Raises:
        TypeError: the class has no Scenario.
        ValueError: the name is taken or it breaks the scene contract's order (a
            shipped scenario registered out of its place in ``focalad_rl.scene.SCENARIOS``).
    """
    scenario = getattr(env_class, "SCENARIO", None)
    if not isinstance(scenario, Scenario):
        raise TypeError(f"{env_class.__qualname__}.SCENARIO must be a focalad_rl.envs.registry.Scenario, "
                         f"got {scenario!r}")
    name, code = scenario.name, len(_ENVS)
    if name in _ENVS or name == S.MIXTURE:
        raise ValueError(f"scenario '{name}' ({env_class.__qualname__}) is already registered")
    contract = S.SCENARIOS[code] if code < len(S.SCENARIOS) else None
    if (contract is not None and name != contract) or (contract is None and name in S.SCENARIOS):
        raise ValueError(f"scenario '{name}' registered as code {code}, where focalad_rl.scene.SCENARIOS has "
                         f"{contract!r}: the shipped scenarios come first, in the contract's order")
    _ENVS[name] = env_class
    _gym_register(name, env_class)


def register_mixture(env_class: type) -> None:
    """Register the per-episode mixture of the registered scenarios as ``focalad/adversarial-v0``."""
    _MIXTURE[S.MIXTURE] = env_class
    _gym_register(S.MIXTURE, env_class)


def check_contract() -> None:
    """Every scenario of the scene contract is registered (the end of ``envs/scenarios/__init__.py``)."""
    missing = [name for name in S.SCENARIOS if name not in _ENVS]
    if missing:
        raise ValueError(f"focalad_rl.scene.SCENARIOS names {', '.join(missing)}, which envs/scenarios/ does "
                         "not register")
