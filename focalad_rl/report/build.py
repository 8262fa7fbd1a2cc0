"""The before-and-after robustness report of a fine-tuning (``focalad-rl report``: commands/report.py).

    focalad-rl report --before pretrained/focalad-highway --after runs/finetune/x/checkpoints/last \
        --baselines no-elai=runs/pretrain/no-elai/checkpoints/last --data data/highway \
        --run runs/finetune/x --out reports/x

``--baselines POLICY|LABEL=POLICY ...`` is evaluate's (:func:`focalad_rl.commands.evaluate.parse_baselines`): the
same policies, the row named LABEL or else the policy's own name; the report's own rows (before, after,
after-seed<i>, the references) are taken.

1. evaluate (or reuse from the cache, :mod:`focalad_rl.report.cache`): open loop on the dataset splits for
   every FocalAD checkpoint; closed loop for every policy plus the references (expert, lookahead-expert,
   idm-planner, constant-velocity, as far as the evaluation package provides them) on the same held-out
   episodes;
2. compare before and after (:mod:`focalad_rl.report.findings`: a change only when significant), read the
   training curves of ``--run``, replay the episodes where the two part ways in failure
   (:mod:`focalad_rl.report.qualitative`), draw the figures (the headline failure rates first);
3. write ``metrics.json`` (everything the report shows), then build ``report.md`` and a self-contained
   ``index.html`` from the metrics.json just written, so every printed number is read from it.

metrics.json::

    {"format": 1, "title", "command", "order": [policy names in report order],
     "policies": {name: {"role", "kind", "source", "fingerprint"}},   # before, after, after-seed<i>,
                                                                      # baselines, references
     "data": {"root", "manifest_sha256", "splits"} | null,
     "open_loop": {name: {split: flat metrics (planning.stp3.*, planning.uniad.*, motion.*, topk_recall)}},
     "closed_loop": {"protocol", "policies": {name: {"env_config", "table", "records", "wall_s"}}},
                                                                      # protocol.env: the env section, if any
     "findings": [finding, ...],                                      # see focalad_rl.report.findings
     "headline": one sentence: what changed significantly (findings.headline_sentence),
     "increase_rate": {"closed_loop" | "open_loop": {name: {"nominal", "adversarial", "factor"}}},
     "training": {"run", "source", "curves": {name: [[frames, value], ...]}} | null,
     "qualitative": [case with "files", "replay_failed", "replay_endings", "replay_matches"
                     (and "adversary", the draw, for a mined file's episode)], "qualitative_note",
     "figures": {"headline", "increase_rate", "training_curves": path (each only when drawn)}, "cache": {...},
     "timing_s": {...}}

Strict JSON (no NaN): undefined values are ``null``.

The config's ``env:`` section is evaluate's: further env config merged into every closed-loop episode and every
qualitative replay after the protocol's and the policy's keys (:data:`~focalad_rl.evaluation.closed_loop.OWN_ENV_KEYS`
refused, checked by the env layer when the config loads). A non-empty section is part of the cache key and recorded
as ``closed_loop.protocol.env``; ``env: {}`` changes nothing (the same cache keys, the same metrics.json).
"""

from __future__ import annotations

import json
import math
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from focalad_rl.config import ConfigError, param
from focalad_rl.data.dataset import load_manifest
from focalad_rl.data.shards import DatasetError
from focalad_rl.envs.config import check_env_section
from focalad_rl.envs.stock import stock_scenario
from focalad_rl.evaluation.checkpoint_scoring import EvaluateConfig
from focalad_rl.evaluation.closed_loop import OWN_ENV_KEYS, ClosedLoopConfig, suite_scenarios
from focalad_rl.evaluation.policies import BASELINE_NAMES
from focalad_rl.evaluation.scenario_file import load_scenario_file
from focalad_rl.metrics.episode_metrics import collision_increase_factor
from focalad_rl.report.cache import EvaluationCache, dataset_fingerprint
from focalad_rl.report.curves import read_training_curves
from focalad_rl.report.document import build_document
from focalad_rl.report.figures import headline_figure, increase_rate_figure, training_curves_figure
from focalad_rl.report.findings import closed_loop_findings, decisive_p, headline_sentence, open_loop_findings
from focalad_rl.report.html import render_html
from focalad_rl.report.markdown import render_markdown
from focalad_rl.report.qualitative import QualitativeConfig, contrasting_episodes, write_evidence
from focalad_rl.report.results import REFERENCES, PolicySpec, closed_loop_results, open_loop_results
from focalad_rl.runs import write_json_atomic

FORMAT_VERSION = 1
RESERVED_NAMES = ("before", "after", *BASELINE_NAMES)
NOMINAL_SPLIT, ADVERSARIAL_SPLIT = "nominal-val", "adversarial-val"


@dataclass
class ReportConfig:
    """``focalad-rl report``: what to evaluate and how."""

    title: str = param("FocalAD robustness report: before vs after fine-tuning", doc="report heading")
    open_loop_splits: list[str] = param(  # noqa: RUF009
        default_factory=lambda: [NOMINAL_SPLIT, ADVERSARIAL_SPLIT],
        doc="dataset splits scored open loop (with --data)")
    suites: list[str] = param(default_factory=lambda: ["nominal", "adversarial"],  # noqa: RUF009
                              doc="closed-loop suites, or one scenario file mined by `focalad-rl mine` (replayed)")
    references: list[str] = param(  # noqa: RUF009
        default_factory=lambda: list(REFERENCES), choices=BASELINE_NAMES,
        doc="reference policies driven on the same episodes (search-expert, the solvable bound, on request)")
    closed_loop: ClosedLoopConfig = field(default_factory=ClosedLoopConfig)
    batch_size: int = param(256, low=1, doc="open-loop batch size")
    device: str = param("cpu", choices=("auto", "cpu", "cuda"), doc="open-loop device")
    threads: int = param(2, low=1, high=256, doc="torch CPU threads for open loop")
    verify_data: bool = param(True, doc="check shard checksums when opening the dataset")
    cache: bool = param(True, doc="reuse cached evaluations (false = evaluate everything afresh)")
    cache_dir: str = param("reports/.cache", doc="where cached evaluations live")
    qualitative: QualitativeConfig = field(default_factory=QualitativeConfig)
    env: dict[str, Any] = param(default_factory=dict,  # noqa: RUF009
                                doc="further env config of the closed-loop episodes and the qualitative replays "
                                    "(envs/config.py: reward weights, detection_noise, …), as evaluate's env "
                                    "section; difficulty and duration are closed_loop's, adversary a mined draw's, "
                                    "ego_driver and action the policy's")

    def __post_init__(self) -> None:
        # the env layer's validator (ConfigError): a typo fails before any model loads or episode runs
        check_env_section(self.env, OWN_ENV_KEYS, "report")
        if not (len(self.suites) == 1 and str(self.suites[0]).endswith(".json")):  # a mined file is read later
            try:  # an unknown word (or a shift, which only evaluate plays) fails before any model loads
                scenarios = suite_scenarios(self.suites)
            except ValueError as err:
                raise ConfigError(f"report: suites: {err}") from None
            stock = [s for s in scenarios if stock_scenario(s) is not None]
            if stock and "expert" in self.references:  # it drives the ego inside our suite's simulator
                others = [r for r in self.references if r != "expert"]
                raise ConfigError(f"report: references: 'expert' cannot play {stock[0]} (highway-env's own env); "
                                  f"leave it out, e.g. --set 'references=[{', '.join(others)}]'")


def policy_specs(before: str, after: str, baselines: dict[str, str], references: list[str],
                 after_seeds: list[str] = ()) -> list[PolicySpec]:
    """The compared policies in report order; one-line ConfigError for a bad name or path."""
    try:
        specs = [PolicySpec.from_source("before", "before", before),
                 PolicySpec.from_source("after", "after", after)]
        specs += [PolicySpec.from_source(f"after-seed{i}", "after-seed", source)
                  for i, source in enumerate(after_seeds, start=1)]
        for name, source in baselines.items():
            if name in RESERVED_NAMES or name.startswith("after-seed"):
                raise ValueError(f"--baselines name {name!r} is reserved ({', '.join(RESERVED_NAMES)})")
            specs.append(PolicySpec.from_source(name, "baseline", source))
        specs += [PolicySpec.from_source(name, "reference", name) for name in references]
    except ValueError as err:
        raise ConfigError(f"report: {err}") from None
    for spec in specs:
        if spec.role in ("before", "after", "after-seed") and spec.kind != "focalad":
            raise ConfigError(f"report: --{spec.name} must be a FocalAD checkpoint directory, got "
                              f"{spec.source}")
    return specs


def build_report(before: str, after: str, baselines: dict[str, str], data: str | None, run: str | None,
                 out: str | Path, config: ReportConfig, command: str = "", after_seeds: list[str] = ()
                 ) -> dict[str, Any]:
    """Evaluate, write metrics.json, figures, report.md and index.html under ``out``; return the metrics as
    read back from metrics.json.

    ``after_seeds``: checkpoints of the same fine-tune from other training seeds; they are scored open loop only
    (closed-loop findings pair "after"'s own episodes with "before"'s) and make the open-loop findings compare
    "before" with the spread of all the after seeds.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    specs = policy_specs(before, after, baselines, config.references, list(after_seeds))
    cache = EvaluationCache(config.cache_dir, enabled=config.cache)
    timing: dict[str, float] = {}
    started = time.perf_counter()
    metrics: dict[str, Any] = {
        "format": FORMAT_VERSION, "title": config.title, "command": command or "build_report(...)",
        "order": [s.name for s in specs],  # metrics.json sorts its keys; this keeps the report's row order
        "policies": {s.name: {"role": s.role, "kind": s.kind, "source": s.source,
                              "fingerprint": s.fingerprint()} for s in specs},
        "data": None, "open_loop": {}, "training": None, "figures": {}}

    if data:
        _stage("open loop", data)
        _check_splits(data, config.open_loop_splits)
        metrics["data"] = {"root": str(data), "manifest_sha256": dataset_fingerprint(data),
                           "splits": list(config.open_loop_splits)}
        evaluate = EvaluateConfig(batch_size=config.batch_size, device=config.device, threads=config.threads,
                                  verify_data=config.verify_data)
        t = time.perf_counter()
        metrics["open_loop"] = open_loop_results(specs, str(data), list(config.open_loop_splits), evaluate,
                                                 cache)
        timing["open_loop"] = time.perf_counter() - t

    _stage("closed loop", f"{len(specs)} policies, {config.closed_loop.episodes_per_scenario} episodes per "
                          "scenario")
    t = time.perf_counter()
    closed = closed_loop_results([s for s in specs if s.role != "after-seed"], list(config.suites),
                                 config.closed_loop, cache, env=config.env)
    timing["closed_loop"] = time.perf_counter() - t
    metrics["closed_loop"] = closed
    tables = {name: p["table"] for name, p in closed["policies"].items()}

    records = {name: p["records"] for name, p in closed["policies"].items()}
    findings = closed_loop_findings(tables["before"], tables["after"], records["before"], records["after"])
    if metrics["open_loop"]:
        seeds = [metrics["open_loop"][s.name] for s in specs if s.role == "after-seed"]
        after_open = [metrics["open_loop"]["after"], *seeds] if seeds else metrics["open_loop"]["after"]
        findings += open_loop_findings(metrics["open_loop"]["before"], after_open)
    metrics["findings"] = strict_json(findings)
    metrics["headline"] = headline_sentence(findings)
    metrics["increase_rate"] = increase_rates(tables, metrics["open_loop"])

    figures = out / "figures"
    shutil.rmtree(figures, ignore_errors=True)  # a figure an earlier build drew and this one does not is stale
    significant = {f["id"].split(".")[1]: decisive_p(f["test"]) for f in findings
                   if f["id"].startswith("closed_loop.") and f["id"].endswith(".failure") and f["significant"]}
    roles = {s.name: s.role for s in specs}
    headline_figure(closed, metrics["order"], roles, significant, figures / "headline.png")
    metrics["figures"]["headline"] = "figures/headline.png"
    if metrics["increase_rate"] and increase_rate_figure(metrics["increase_rate"], figures / "increase_rate.png"):
        metrics["figures"]["increase_rate"] = "figures/increase_rate.png"
    if run:
        metrics["training"] = read_training_curves(run)
        if training_curves_figure(metrics["training"], figures / "training_curves.png"):
            metrics["figures"]["training_curves"] = "figures/training_curves.png"

    t = time.perf_counter()
    metrics["qualitative"], metrics["qualitative_note"] = _qualitative(closed, specs, config, out)
    timing["qualitative"] = time.perf_counter() - t
    metrics["cache"] = cache.summary()
    timing["total"] = time.perf_counter() - started
    metrics["timing_s"] = {k: round(v, 2) for k, v in timing.items()}

    path = write_json_atomic(out / "metrics.json", strict_json(metrics))
    return write_documents(path)


def write_documents(metrics_path: str | Path) -> dict[str, Any]:
    """(Re)build report.md and index.html beside ``metrics_path`` from that file alone; return its dict."""
    metrics_path = Path(metrics_path)
    metrics = json.loads(metrics_path.read_text())
    sections = build_document(metrics)
    root = metrics_path.parent
    (root / "report.md").write_text(render_markdown(metrics["title"], sections))
    (root / "index.html").write_text(render_html(metrics["title"], sections, root))
    return metrics


def increase_rates(tables: dict[str, dict], open_loop: dict[str, dict]) -> dict[str, dict[str, dict]]:
    """Nominal vs adversarial rates and their ratio per policy (the paper's Fig. IncreaseRate).

    Closed loop: the failure rate (the headline rate) of the nominal scenario vs the pooled adversarial
    episodes; open loop: the stp3 planning collision average on nominal-val vs adversarial-val (open loop has no
    failure). Panels without both halves are left out.
    """
    out: dict[str, dict[str, dict]] = {}
    closed = {name: {"nominal": t["scenarios"]["nominal"]["failure"]["rate"],
                     "adversarial": t["adversarial"]["failure"]["rate"],
                     "factor": t["failure_increase_factor"]}
              for name, t in tables.items() if "nominal" in t["scenarios"] and t["adversarial"]["n"]}
    if closed:
        out["closed_loop"] = closed
    key = "planning.stp3.collision_avg"
    opened = {name: {"nominal": r[NOMINAL_SPLIT][key], "adversarial": r[ADVERSARIAL_SPLIT][key],
                     "factor": collision_increase_factor(r[ADVERSARIAL_SPLIT][key], r[NOMINAL_SPLIT][key])}
              for name, r in open_loop.items() if NOMINAL_SPLIT in r and ADVERSARIAL_SPLIT in r}
    if opened:
        out["open_loop"] = strict_json(opened)
    return out


def _qualitative(closed: dict[str, Any], specs: list[PolicySpec], config: ReportConfig, out: Path
                 ) -> tuple[list[dict[str, Any]], str]:
    q = config.qualitative
    records = {name: p["records"] for name, p in closed["policies"].items()}
    cases = contrasting_episodes(records["before"], records["after"], q.max_per_kind, q.fallback_example)
    target = out / "figures" / "qualitative"
    if not cases:
        why = ("qualitative.max_per_kind is 0" if q.max_per_kind == 0 else
               "no episode differs between before and after in failure outcome (fallback_example is off)")
        return [], f"No qualitative episodes: {why}."
    _stage("qualitative", f"replaying {len(cases)} episode(s)")
    sources = {s.name: s.source for s in specs[:2]}
    protocol = closed["protocol"]
    if protocol.get("mined"):  # a mined file's episode replays its draw, as the evaluation played it
        draws = {(e["scenario"], int(e["seed"])): e["adversary"]
                 for e in load_scenario_file(protocol["suites"][0])["scenarios"]}
        cases = [{**case, "adversary": dict(draws[(case["scenario"], case["seed"])])} for case in cases]
    # the episodes' own env section (a mined file's search.env merged with the report's), as they were played
    written = [write_evidence(case, sources, protocol["difficulty"], protocol["duration"], target, q, out,
                              env=protocol.get("env"))
               for case in cases]
    kinds = {c["kind"] for c in cases}
    if kinds == {"example"}:
        note = ("No episode differs between before and after in failure outcome; one example episode is "
                "shown so the plan, motions and ELAI links can still be inspected.")
    else:
        pairs = contrasting_episodes(records["before"], records["after"], 10 ** 9, False)
        fixed, regressed = (sum(c["kind"] == kind for c in pairs) for kind in ("fixed", "regressed"))
        note = (f"{fixed} episode(s) where before failed and after did not, {regressed} where after failed "
                f"and before did not; at most {q.max_per_kind} of each are replayed here.")
    return written, note


def _check_splits(data: str | Path, splits: list[str]) -> None:
    """One-line ConfigError before any evaluation when ``data`` is not a dataset or lacks a split."""
    try:
        known = load_manifest(data)["splits"]
    except DatasetError as err:
        raise ConfigError(f"report: --data {data}: {err}") from None
    missing = [s for s in splits if s not in known]
    if missing:
        raise ConfigError(f"report: --data {data} has no split {missing[0]!r} (it has {', '.join(known)}); "
                          "set open_loop_splits")


def strict_json(value: Any) -> Any:
    """``value`` with nan/inf floats replaced by ``None`` (browsers' JSON.parse rejects NaN)."""
    if isinstance(value, dict):
        return {k: strict_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict_json(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _stage(name: str, detail: str) -> None:
    print(f"report: {name} ({detail})", flush=True)
