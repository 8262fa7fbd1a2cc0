"""Mined scenario files (``hard.json``): the format, a strict loader with one-line errors, and their replay.

A scenario file is JSON (never a pickle)::

    {"format": "focalad-mined-scenarios", "version": 1,
     "mined_against": {"name", "spec", "weights_sha256" (null for rule-based policies)},
     "certificate": "lookahead-expert" | "search-expert",
     "search": {"method": "random" | "cem", "budget", "seed_range", "base_seeds": [low, high), "scenarios", "duration",
                "certify_all"[, "env"]},
     "scenarios": [{"scenario", "seed", "adversary": {name: value}, "draw",
                    "policy": outcome, "certificate": outcome}, ...],   # the kept draws: what a replay plays
     "asr": attack-success table, "bases": [per base episode: every draw tried], "wall_s"}

(outcome = ``{"failure", "collided", "off_road", "progress_m", "steps"}``, see :mod:`.mining`). A replay plays
every entry of ``scenarios`` with each policy through :func:`~focalad_rl.evaluation.closed_loop.run_episode`
and returns the closed-loop result shape (``{"protocol", "policies": {name: {"env_config", "table", "records",
"wall_s", "transfer"}}}``). ``transfer`` is false for the policy the set was mined against (same weights hash,
or the same rule-based name) and true otherwise: its failure rate on the set is the transfer attack success
rate. ``search.env`` (written only when ``mine`` ran with an ``env:`` section) is the further env config the
draws were mined in; a replay plays it, overlaid by the replaying command's own ``env:`` section.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from focalad_rl.config import InputError
from focalad_rl.data.shards import sha256_file
from focalad_rl.envs.config import check_env_section
from focalad_rl.envs.registry import PARAMS
from focalad_rl.evaluation.closed_loop import OWN_ENV_KEYS, EpisodeJob, _record_dict, _run_jobs
from focalad_rl.evaluation.mining import CERTIFICATE
from focalad_rl.evaluation.policies import FocalADPolicy, SB3Policy
from focalad_rl.metrics.episode_metrics import closed_loop_table

FORMAT = "focalad-mined-scenarios"
VERSION = 1
DURATION_RANGE = (1.0, 300.0)  # s, as the env's ``duration``


class ScenarioFileError(InputError):
    """A scenario file that cannot be replayed; the message is one line naming file, key, value and range."""


def weights_sha256(policy) -> str | None:
    """SHA-256 of the weights a policy acts with (FocalAD ``model.safetensors`` or the SB3 export); ``None``
    for rule-based and privileged planners, which have no weights."""
    if isinstance(policy, FocalADPolicy):
        return sha256_file(Path(policy.checkpoint) / "model.safetensors")
    if isinstance(policy, SB3Policy):
        return sha256_file(Path(policy.path) if policy.pickled else Path(policy.path) / SB3Policy.WEIGHTS_FILE)
    return None


def scenario_file(policy, spec: str, result: dict[str, Any], search: dict[str, Any]) -> dict[str, Any]:
    """The file's content for a :func:`~focalad_rl.evaluation.mining.mine` ``result`` against ``policy``."""
    kept = [{"scenario": b["scenario"], "seed": b["seed"], "draw": d["draw"], "adversary": d["adversary"],
             "policy": d["policy"], "certificate": d["certificate"]}
            for b in result["bases"] for d in b["draws"] if d["kept"]]
    firsts, seen = [], set()
    for entry in kept:  # certify_all may keep several draws of a base; the set holds the first of each
        if (entry["scenario"], entry["seed"]) not in seen:
            seen.add((entry["scenario"], entry["seed"]))
            firsts.append(entry)
    return {"format": FORMAT, "version": VERSION,
            "mined_against": {"name": policy.name, "spec": spec, "weights_sha256": weights_sha256(policy)},
            "certificate": result.get("certificate", CERTIFICATE), "search": search, "scenarios": firsts, "asr": result["asr"],
            "bases": result["bases"], "wall_s": result["wall_s"]}


def load_scenario_file(path: str | Path) -> dict[str, Any]:
    """Read and check a scenario file; raises :class:`ScenarioFileError` (one line) on anything it cannot replay."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ScenarioFileError(f"{path}: no such scenario file") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ScenarioFileError(f"{path}: not a JSON scenario file ({str(err).splitlines()[0]})") from None

    def bad(key: str, value: Any, allowed: str) -> ScenarioFileError:
        return ScenarioFileError(f"{path}: '{key}' = {json.dumps(value)[:80]} ({allowed})")

    if not isinstance(data, dict):
        raise bad("<top level>", type(data).__name__, "must be an object")
    if data.get("format") != FORMAT:
        raise bad("format", data.get("format"), f"must be '{FORMAT}'")
    if data.get("version") != VERSION:
        raise bad("version", data.get("version"), f"must be {VERSION}")
    duration = data.get("search", {}).get("duration") if isinstance(data.get("search"), dict) else None
    if not _number(duration) or not DURATION_RANGE[0] <= duration <= DURATION_RANGE[1]:
        raise bad("search.duration", duration, f"seconds in [{DURATION_RANGE[0]}, {DURATION_RANGE[1]}]")
    if "env" in data["search"]:
        try:
            check_env_section(data["search"]["env"], OWN_ENV_KEYS, "mine")
        except ValueError as err:
            raise ScenarioFileError(f"{path}: 'search.env': {err}") from None
    entries = data.get("scenarios")
    if not isinstance(entries, list):
        raise bad("scenarios", entries, "must be a list of mined scenarios")
    for i, entry in enumerate(entries):
        key = f"scenarios[{i}]"
        if not isinstance(entry, dict):
            raise bad(key, entry, "must be an object with scenario, seed, adversary")
        scenario = entry.get("scenario")
        if scenario not in PARAMS:
            raise bad(f"{key}.scenario", scenario, f"one of {', '.join(PARAMS)}")
        seed = entry.get("seed")
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**32:
            raise bad(f"{key}.seed", seed, f"an integer in [0, {2**32 - 1}]")
        adversary = entry.get("adversary")
        if not isinstance(adversary, dict) or set(adversary) != set(PARAMS[scenario]):
            names = sorted(adversary) if isinstance(adversary, dict) else adversary
            raise bad(f"{key}.adversary", names, f"must give exactly {', '.join(PARAMS[scenario])}")
        for name, value in adversary.items():
            low, high = PARAMS[scenario][name].bounds
            if not _number(value) or not low <= value <= high:
                raise bad(f"{key}.adversary.{name}", value, f"{PARAMS[scenario][name].unit} in [{low}, {high}]")
    return data


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def replay(policies: Sequence, data: dict[str, Any], workers: int = 1, source: str = "",
           env: dict[str, Any] | None = None) -> dict[str, Any]:
    """Play every mined scenario of ``data`` (a loaded file) with every policy; the closed-loop result shape.
    ``env``: further env config, over the file's ``search.env`` (the protocol records the merge when not empty)."""
    duration = float(data["search"]["duration"])
    entries = data["scenarios"]
    env = {**data["search"].get("env", {}), **(env or {})}
    check_env_section(env, OWN_ENV_KEYS, "closed loop")
    jobs = [EpisodeJob(k, e["scenario"], int(e["seed"]), i, 0.5, duration, tuple(e["adversary"].items()), env)
            for k in range(len(policies)) for i, e in enumerate(entries)]
    records = _run_jobs(list(policies), jobs, workers)
    against = data.get("mined_against", {})
    scenarios = sorted({e["scenario"] for e in entries})
    result = {"protocol": {"scenario_file": str(source), "mined_against": against,
                           "certificate": data.get("certificate"), "search": data["search"],
                           "scenarios": scenarios, "episodes": len(entries), "duration": duration,
                           **({"env": env} if env else {})},
              "policies": {}}
    for k, policy in enumerate(policies):
        mine = [r for job, r in zip(jobs, records) if job.policy == k]
        digest = weights_sha256(policy)
        same = digest == against.get("weights_sha256") if digest else policy.name == against.get("name")
        result["policies"][policy.name] = {
            "env_config": dict(policy.env_config), "table": closed_loop_table(mine) if mine else {},
            "records": [_record_dict(r) for r in mine], "transfer": not same,
            "wall_s": round(float(sum(r.extra["wall_s"] for r in mine)), 3)}
    return result
