"""Evaluation of every policy the report compares, through the cache.

A report compares *roles*: "before" (the pretrained checkpoint), "after" (the fine-tuned one), any number of
named baselines (any policy ``evaluate --baselines`` takes) and the references (the privileged expert and constant
velocity, which bound the range: the expert should rarely crash, constant velocity shows the adversaries'
bite; the lookahead expert and the IDM planner, where the evaluation package provides them, say what is
solvable through the same interface and what a rule-based planner manages). Open loop scores the FocalAD checkpoints on dataset splits; closed loop drives every policy through the
same held-out episodes (:func:`focalad_rl.evaluation.closed_loop.compare_closed_loop`), and only the policies
the cache does not already hold are run.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import focalad_rl
from focalad_rl.evaluation.checkpoint_scoring import evaluate_checkpoint
from focalad_rl.evaluation.closed_loop import (
    ClosedLoopConfig,
    compare_closed_loop,
    held_out_seeds,
    suite_scenarios,
)
from focalad_rl.evaluation.escape_rule import DEFAULT_CHECKPOINT
from focalad_rl.evaluation.policies import BASELINE_NAMES, REFERENCE_POLICIES, SB3Policy, policy_from_spec
from focalad_rl.evaluation.scenario_file import load_scenario_file, replay
from focalad_rl.report.cache import EvaluationCache, checkpoint_fingerprint, dataset_fingerprint, file_sha256

ROLES = ("before", "after", "after-seed", "baseline", "reference")
#: the reference rows every closed-loop table carries by default, in report order
REFERENCES = REFERENCE_POLICIES


@dataclass(frozen=True)
class PolicySpec:
    """One compared policy.

    Attributes:
        name: row label in every table and key in metrics.json.
        role: one of :data:`ROLES`.
        kind: "focalad" (checkpoint directory), "sb3" (a run directory or spec file of baseline-sb3's safe export,
            or a .zip) or "reference" (a policy by name: one of :data:`REFERENCES` or the other
            ``evaluation.policies.BASELINE_NAMES``).
        source: the checkpoint directory, the SB3 path, or the policy's name.
    """

    name: str
    role: str
    kind: str
    source: str

    @classmethod
    def from_source(cls, name: str, role: str, source: str) -> PolicySpec:
        """Infer the kind from ``source``; raises ValueError naming what is missing."""
        if role not in ROLES:
            raise ValueError(f"role {role!r} is not one of {ROLES}")
        if source in BASELINE_NAMES:
            return cls(name, role, "reference", source)
        path = Path(source)
        if SB3Policy.handles(path):
            return cls(name, role, "sb3", str(path))
        if (path / "config.json").is_file():
            return cls(name, role, "focalad", str(path))
        raise ValueError(f"{name}: {source} is neither a checkpoint directory (with config.json), an SB3 run "
                         f"directory or .zip nor one of {list(BASELINE_NAMES)}")

    def fingerprint(self) -> dict[str, str]:
        """What the policy's behaviour is a function of (see :mod:`focalad_rl.report.cache`)."""
        if self.kind == "focalad":
            return {"kind": "focalad", **checkpoint_fingerprint(self.source)}
        if self.kind == "sb3":
            path = Path(self.source)
            if path.suffix == ".zip":
                return {"kind": "sb3", "zip_sha256": file_sha256(path)}
            export = path if path.is_dir() else path.parent  # the safe export: weights + spec
            return {"kind": "sb3", "weights_sha256": file_sha256(export / SB3Policy.WEIGHTS_FILE),
                    "spec_sha256": file_sha256(export / SB3Policy.SPEC_FILE)}
        plan = {"plan": checkpoint_fingerprint(DEFAULT_CHECKPOINT)} if self.source == "escape-rule" else {}
        return {"kind": "reference", "policy": self.source, "version": focalad_rl.__version__, **plan}

    def evaluable(self):
        """The closed-loop adapter (:mod:`focalad_rl.evaluation.policies`), named ``self.name``."""
        policy = policy_from_spec(self.source)  # the same rule as `evaluate --baselines`
        policy.name = self.name  # the references keep their own names unless the report renames them
        return policy


def open_loop_results(specs: list[PolicySpec], data: str, splits: list[str], evaluate_config,
                      cache: EvaluationCache) -> dict[str, dict[str, dict[str, float]]]:
    """``{policy name: {split: flat open-loop metrics}}`` for the FocalAD checkpoints among ``specs``.

    Args:
        evaluate_config: a :class:`focalad_rl.evaluation.checkpoint_scoring.EvaluateConfig` (batch size, device, threads, checks).
    """
    data_sha = dataset_fingerprint(data)
    out: dict[str, dict[str, dict[str, float]]] = {}
    for spec in specs:
        if spec.kind != "focalad":
            continue
        fingerprint = spec.fingerprint()
        parts = {split: {"policy": fingerprint, "dataset_sha256": data_sha, "split": split}
                 for split in splits}
        results = {split: cache.load("open_loop", parts[split]) for split in splits}
        missing = [split for split, value in results.items() if value is None]
        if missing:
            fresh = evaluate_checkpoint(spec.source, data, missing, evaluate_config)
            for split, value in fresh.items():
                cache.store("open_loop", parts[split], value)
                results[split] = value
        out[spec.name] = results
    return out


def _result(protocol: dict[str, Any], specs: list[PolicySpec], cached: dict[str, dict]) -> dict[str, Any]:
    """``{"protocol", "policies": {name: cached value without its protocol}}`` in the order of ``specs``."""
    return {"protocol": protocol,
            "policies": {spec.name: {k: v for k, v in cached[spec.name].items() if k != "protocol"} for spec in specs}}


def mined_results(specs: list[PolicySpec], path: str, config: ClosedLoopConfig, cache: EvaluationCache,
                  env: dict[str, Any] | None = None) -> dict[str, Any]:
    """Every policy on the scenarios of a mined file (``focalad-rl mine``), cached per policy, file content and
    (when not empty) the report's ``env`` section, which the replay merges over the file's ``search.env``.

    The protocol is the replay's (scenario_file, mined_against, scenarios, episodes, duration) plus the fields the
    report prints for a suite (episodes per scenario, seeds, difficulty 0.5 as the replay uses, ``mined``).
    """
    data = load_scenario_file(path)
    digest = file_sha256(Path(path))
    env = dict(env or {})
    parts = {spec.name: {"policy": spec.fingerprint(), "scenario_file": digest, **({"env": env} if env else {})}
             for spec in specs}
    cached = {spec.name: cache.load("closed_loop", parts[spec.name]) for spec in specs}
    todo = [spec for spec in specs if cached[spec.name] is None]
    if todo:
        fresh = replay([spec.evaluable() for spec in todo], data, config.workers, source=str(path), env=env)
        for spec in todo:
            cached[spec.name] = {"protocol": fresh["protocol"], **fresh["policies"][spec.name]}
            cache.store("closed_loop", parts[spec.name], cached[spec.name])
    protocol = dict(next(iter(cached.values()))["protocol"])
    counts = {s: sum(e["scenario"] == s for e in data["scenarios"]) for s in protocol["scenarios"]}
    protocol.update({"suites": [str(path)], "episodes_per_scenario": max(counts.values(), default=0),
                     "seed_base": min((int(e["seed"]) for e in data["scenarios"]), default=0),
                     "seeds": {s: [int(e["seed"]) for e in data["scenarios"] if e["scenario"] == s]
                               for s in protocol["scenarios"]},
                     "difficulty": 0.5, "mined": True, "route": "speed_limit x duration"})
    return _result(protocol, specs, cached)


def closed_loop_results(specs: list[PolicySpec], suites: list[str], config: ClosedLoopConfig,
                        cache: EvaluationCache, env: dict[str, Any] | None = None) -> dict[str, Any]:
    """Every policy on the same held-out episodes, reusing cached policies. ``env``: the report's env section,
    merged into every episode (part of the cache key when not empty, so ``{}`` keeps the keys it always had).

    Returns:
        ``{"protocol": compare_closed_loop's protocol, "policies": {name: {"env_config", "table", "records",
        "wall_s"}}}`` in the order of ``specs``.
    """
    if len(suites) == 1 and str(suites[0]).endswith(".json"):
        return mined_results(specs, suites[0], config, cache, env)
    env = dict(env or {})
    protocol_key = {"suites": list(suites), "scenarios": suite_scenarios(suites),
                    "seeds": held_out_seeds(config.episodes_per_scenario, config.seed_base),
                    "difficulty": float(config.difficulty), "duration": float(config.duration),
                    **({"env": env} if env else {})}
    parts = {spec.name: {"policy": spec.fingerprint(), "protocol": protocol_key} for spec in specs}
    cached = {spec.name: cache.load("closed_loop", parts[spec.name]) for spec in specs}
    todo = [spec for spec in specs if cached[spec.name] is None]
    protocol = next((v["protocol"] for v in cached.values() if v is not None), None)
    if todo:
        fresh = compare_closed_loop([spec.evaluable() for spec in todo], suites, config.episodes_per_scenario,
                                    config.seed_base, config.difficulty, config.duration, config.workers,
                                    env=env)
        protocol = fresh["protocol"]
        for spec in todo:
            value = {"protocol": protocol, **fresh["policies"][spec.name]}
            cache.store("closed_loop", parts[spec.name], value)
            cached[spec.name] = value
    return _result(protocol, specs, cached)
