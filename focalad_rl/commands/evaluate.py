"""``focalad-rl evaluate``: score a checkpoint open loop on dataset splits and closed loop in the scenario suite.

    focalad-rl evaluate --checkpoint pretrained/focalad-highway --data data/highway \
        --open-loop nominal-val adversarial-val --out runs/evaluate/focalad
    focalad-rl evaluate --checkpoint pretrained/focalad-highway --closed-loop nominal adversarial \
        --episodes 20 --baselines expert constant-velocity runs/sb3/x --workers 2
    focalad-rl evaluate --checkpoint pretrained/focalad-highway-ppo --closed-loop shift --protocol validation \
        --episodes 40 --baselines idm-planner escape-rule idm-mobil-planner lookahead-expert

Writes ``metrics.json`` ({"checkpoint", "open_loop": {split: flat metrics}, "closed_loop": the result of
:func:`focalad_rl.evaluation.closed_loop.compare_closed_loop` — {"protocol", "policies": {name: {"env_config",
"table", "records", "wall_s"}}}}; each part only when asked for) and prints tables shaped like the paper's
(planning L2 / collision at 1/2/3 s in both conventions, motion minADE/minFDE/MR/EPA, top-k recall; closed loop
per scenario with 95 % intervals). The checkpoint and every ``--baselines`` entry play the same held-out episodes.
``--closed-loop shift`` (or ``shift:<name>``, envs/shifts.py) plays the adversarial suite (or the other suites
given) unshifted and under each shifted condition on the same seeds, prints a table per shift and a summary of
each policy's failure per shift beside its unshifted failure, and stores the shifted parts beside the unshifted
ones (``closed_loop.policies[name].shifts``, ``closed_loop.shift_summary``).

``--baselines POLICY|LABEL=POLICY ...`` is spelled and read the same way by ``focalad-rl report``
(:func:`parse_baselines`): POLICY is a reference name, a checkpoint directory or an SB3 run directory; LABEL names
the row, else the policy's own name does (a checkpoint's directory name, ``sb3-<variant>``, the reference's name).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from focalad_rl.checkpoint import read_checkpoint_info
from focalad_rl.config import ConfigError
from focalad_rl.envs.shifts import SHIFT_SUITE, SHIFTS, check_shift_env, split_shifts
from focalad_rl.evaluation.checkpoint_scoring import EvaluateConfig, evaluate_checkpoint, tested_weights
from focalad_rl.evaluation.closed_loop import (
    ClosedLoopConfig,
    compare_closed_loop,
    held_out_seeds,
    suite_scenarios,
)
from focalad_rl.evaluation.policies import BASELINE_NAMES, FocalADPolicy, policy_from_spec
from focalad_rl.evaluation.protocol import (
    BLOCKS,
    TEST_LOG,
    TEST_MIN_EPISODES,
    append_test_log,
    check_mining_seeds,
    git_state,
    log_entry,
)
from focalad_rl.evaluation.scenario_file import load_scenario_file, replay
from focalad_rl.metrics import format_motion_table, format_planning_table
from focalad_rl.metrics.table import format_closed_loop_table, format_shift_table

CONFIG = EvaluateConfig

#: ``--baselines`` of evaluate and report: one spelling, one meaning (:func:`parse_baselines`)
BASELINES_HELP = (f"also run these policies: {', '.join(BASELINE_NAMES)}, a checkpoint directory or an SB3 run "
                  "directory (baseline-sb3's safe export); LABEL=POLICY names its row LABEL, else the row is the "
                  "policy's own name (a checkpoint's directory name, sb3-<variant>, the reference's name)")


def add_baselines_argument(parser) -> None:
    parser.add_argument("--baselines", nargs="+", action="extend", default=[], metavar="POLICY",
                        help=BASELINES_HELP)


def parse_baselines(items: Sequence[str], device: str = "cpu", trust_pickle: bool = False,
                    taken: Mapping[str, str] | None = None) -> list[tuple[str, Any]]:
    """``--baselines`` of evaluate and report: (POLICY, the policy named by its row) per item, in order.

    An item is ``POLICY`` or ``LABEL=POLICY`` (an existing path is a POLICY even when it holds "="); the row is
    LABEL, else the policy's own name (:func:`~focalad_rl.evaluation.policies.policy_from_spec` reads both).
    ValueError, one line: an empty LABEL or POLICY, a policy that does not load, a row name another row has
    (``taken``: row name → which row, e.g. ``{"last": "--checkpoint"}``; or an earlier item).
    """
    out, rows = [], dict(taken or {})
    for item in items:
        label, sep, word = item.partition("=")
        if not sep or Path(item).exists():
            word = item
        elif not label or not word:
            raise ValueError(f"--baselines {item!r}: write POLICY or LABEL=POLICY")
        policy = policy_from_spec(item, device, trust_pickle)
        if policy.name in rows:
            raise ValueError(f"--baselines {item!r}: row name {policy.name!r} is taken by {rows[policy.name]}; "
                             "name the row with LABEL=POLICY")
        rows[policy.name] = item
        out.append((word, policy))
    return out


def add_arguments(parser) -> None:
    parser.add_argument("--checkpoint", required=True, help="checkpoint directory (model.safetensors + config.json)")
    parser.add_argument("--data", default="data/highway", help="dataset root for --open-loop")
    parser.add_argument("--open-loop", nargs="*", default=[], metavar="SPLIT", help="dataset splits to score")
    parser.add_argument("--closed-loop", nargs="*", default=[], metavar="SUITE",
                        help="closed-loop suites (nominal, adversarial, a scenario, stock:<highway-env id>), "
                             f"'{SHIFT_SUITE}' or '{SHIFT_SUITE}:<name>' ({', '.join(SHIFTS)}: those suites, the "
                             "adversarial one by default, also under shifted conditions no recipe trained on), or "
                             "one mined scenario file (hard.json of focalad-rl mine) to replay")
    parser.add_argument("--episodes", type=int, help="closed-loop episodes per scenario (overrides config)")
    add_baselines_argument(parser)
    parser.add_argument("--trust-pickle", action="store_true",
                        help="also load an SB3 .zip without a safe export via PPO.load, which unpickles it: "
                             "a crafted file runs code on this machine; only for files you made yourself")
    parser.add_argument("--workers", type=int, help="closed-loop worker processes (overrides config)")
    parser.add_argument("--protocol", choices=tuple(BLOCKS),
                        help="play this protocol block's closed-loop seeds (evaluation/protocol.py): validation for "
                             f"every choice; test once per shipped checkpoint, >= {TEST_MIN_EPISODES} episodes per "
                             "scenario, logged to --test-log")
    parser.add_argument("--test-log", default=TEST_LOG, metavar="JSONL",
                        help="where --protocol test appends who was tested, when and on which commit")


def print_tables(name: str, results: dict) -> None:
    for split, m in results.items():
        print(f"\n## {name} on {split} ({int(m['samples'])} samples)\n")
        for convention in ("stp3", "uniad"):
            rows = {name: {k.split(".")[-1]: v for k, v in m.items() if k.startswith(f"planning.{convention}.")}}
            print(format_planning_table(rows, convention=convention))
            print()
        print(format_motion_table({name: {k.split(".")[-1]: v for k, v in m.items() if k.startswith("motion.")}}))
        print(f"\ntop-k recall of critical agents: {m['topk_recall']:.3f} ({int(m['critical_agents'])} critical)")


def evaluate_closed_loop_suites(checkpoint: str, suites: list[str], baselines: list[str],
                                config: ClosedLoopConfig, device: str = "cpu", trust_pickle: bool = False,
                                env: dict[str, Any] | None = None, protocol: str | None = None) -> dict:
    """The checkpoint and the baselines on the same held-out closed-loop episodes (``compare_closed_loop``);
    the networks act on ``device`` (auto, cpu or cuda); ``trust_pickle`` lets an SB3 .zip be unpickled;
    ``env`` is the config's env section (further env config of every episode); ``protocol``: a block of
    :data:`~focalad_rl.evaluation.protocol.BLOCKS` whose seeds are played (``config.seed_base`` is set to them;
    a scenario file's bases must be the block's)."""
    files = [s for s in suites if s.endswith(".json")]  # a mined scenario file (focalad-rl mine) is replayed
    try:  # bad words on the command line: one line, not a traceback; errors while driving stay tracebacks
        if config.episodes_per_scenario < 1 or config.workers < 1:
            raise ValueError("--episodes and --workers must be at least 1")
        if files and split_shifts(suites)[1]:
            raise ValueError(f"--closed-loop {files[0]}: a scenario file is replayed as it was mined, not under "
                             f"'{SHIFT_SUITE}' (play shifts on the suites instead)")
        if files and len(suites) > 1:
            raise ValueError(f"--closed-loop {files[0]}: a scenario file is replayed alone, not with other suites")
        mined = load_scenario_file(files[0]) if files else None
        if protocol is not None:
            _check_protocol(protocol, config, mined)
        if not files:
            suite_scenarios(suites, allow_shifts=True)
            check_shift_env(env or {}, split_shifts(suites)[1])
            held_out_seeds(config.episodes_per_scenario, config.seed_base, protocol == "test")
        read_checkpoint_info(checkpoint)  # the policy loads lazily; a wrong path should fail before any episode
        policy = FocalADPolicy(checkpoint, device=device)
        policies = [policy] + [p for _, p in parse_baselines(baselines, device, trust_pickle, taken={policy.name: "--checkpoint"})]
    except ValueError as err:
        raise ConfigError(f"evaluate: {err}") from None
    if mined is not None:
        return replay(policies, mined, config.workers, source=files[0], env=env)
    return compare_closed_loop(policies, suites, config.episodes_per_scenario, config.seed_base,
                               config.difficulty, config.duration, config.workers, env=env,
                               allow_test=protocol == "test")


def _check_protocol(protocol: str, config: ClosedLoopConfig, mined: dict | None) -> None:
    """Point ``config`` at the block's closed-loop seeds; refuse a test run that is too small, or a scenario
    file mined on another block's bases (ValueError, one line)."""
    if mined is not None:
        low, high = mined["search"]["base_seeds"]
        check_mining_seeds(protocol, [low, high - 1])
        return
    config.seed_base = BLOCKS[protocol].closed_loop[0]
    if protocol == "test" and config.episodes_per_scenario < TEST_MIN_EPISODES:
        raise ValueError(f"--protocol test needs --episodes >= {TEST_MIN_EPISODES} per scenario, got "
                         f"{config.episodes_per_scenario}: the test block is played once, so play it in full")


def run(args, config: EvaluateConfig, run_dir) -> int:
    started = git_state() if getattr(args, "protocol", None) == "test" else None  # the commit that runs
    if args.episodes is not None:
        config.closed_loop.episodes_per_scenario = args.episodes
    if args.workers is not None:
        config.closed_loop.workers = args.workers
    if not args.open_loop and not args.closed_loop:
        raise ConfigError("evaluate: give --open-loop SPLIT [SPLIT ...] and/or --closed-loop SUITE [SUITE ...]")
    metrics: dict = {"checkpoint": args.checkpoint}
    if args.open_loop:
        results = evaluate_checkpoint(args.checkpoint, args.data, args.open_loop, config)
        metrics.update({"data": args.data, "open_loop": results})
        print_tables(args.checkpoint, results)
    if args.closed_loop:
        closed = evaluate_closed_loop_suites(args.checkpoint, args.closed_loop, args.baselines,
                                             config.closed_loop, config.device,
                                             trust_pickle=getattr(args, "trust_pickle", False), env=config.env,
                                             protocol=getattr(args, "protocol", None))
        metrics["closed_loop"] = closed
        if getattr(args, "protocol", None):
            closed["protocol"]["block"] = args.protocol
        p = closed["protocol"]
        for name, result in closed["policies"].items():
            if "scenario_file" in p:
                print(f"\n## {name} on the {p['episodes']} mined scenarios of {p['scenario_file']} (mined against "
                      f"{p['mined_against'].get('name')}; {'transfer' if result['transfer'] else 'adaptive'})\n")
                if result["table"]:
                    print(format_closed_loop_table(result["table"]))
                continue
            print(f"\n## {name} closed loop ({p['episodes_per_scenario']} episodes per scenario, seeds "
                  f"{p['seed_base']}+, difficulty {p['difficulty']}, {p['duration']} s"
                  f"{', env ' + json.dumps(p['env']) if p.get('env') else ''})\n")
            print(format_closed_loop_table(result["table"]))
            for shift, part in result.get("shifts", {}).items():
                changed = json.dumps(p["shifts"][shift]["env"])
                print(f"\n## {name} under shift {shift} ({changed}; the same seeds)\n")
                print(format_closed_loop_table(part["table"]))
        if closed.get("shift_summary"):
            print("\n## Shifted conditions: failure per shift beside the unshifted failure on the same seeds\n")
            print(format_shift_table(closed["shift_summary"]))
    run_dir.write_metrics(metrics)
    print(f"\nmetrics: {run_dir.metrics_path}")
    if args.closed_loop and getattr(args, "protocol", None) == "test":
        print(f"test log: {_log_test_run(args, metrics['closed_loop']['protocol'], run_dir.metrics_path, started)}")
    return 0


def _log_test_run(args, protocol: dict[str, Any], output, started: dict[str, Any] | None = None) -> Path:
    """Append this run of the test block to ``args.test_log``: the checkpoint and every baseline with its
    weights' sha256, and what was played (suites, or a mined file's bases)."""
    tested = [("--checkpoint", args.checkpoint, FocalADPolicy(args.checkpoint)),
              *(("--baselines", item, policy) for item, (_, policy) in
                zip(args.baselines, parse_baselines(args.baselines), strict=True))]
    who = [{"spec": f"{flag} {spec}", "name": policy.name, "weights_sha256": tested_weights(policy)}
           for flag, spec, policy in tested]
    if "search" in protocol:  # a replayed scenario file: its base seeds
        low, high = protocol["search"]["base_seeds"]
    else:
        seeds = next(iter(protocol["seeds"].values()))
        low, high = seeds[0], seeds[-1] + 1
    entry = log_entry("evaluate", who, args.closed_loop, protocol.get("difficulty"),
                      protocol.get("episodes_per_scenario", protocol.get("episodes")), output, [low, high - 1],
                      state=started)
    return append_test_log(args.test_log, entry)
