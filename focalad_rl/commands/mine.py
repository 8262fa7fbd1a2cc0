"""``focalad-rl mine``: search adversary parameters for certified failures of a policy and write a scenario file.

    focalad-rl mine --policy pretrained/focalad-highway --scenarios adversarial --base-seeds 600000:600010 \
        --budget 8 --workers 2 --out hard.json

``--policy`` is anything ``evaluate --baselines`` accepts (a name such as ``idm-planner``, a checkpoint directory,
an SB3 run directory). ``--scenarios`` takes suite words (``adversarial``) or scenario names. ``--base-seeds A:B``
plays seeds A … B-1 of every scenario; they must lie in a mining range (held-out 600000:700000 for evaluation
sets, training 700000:800000 for fine-tuning pools). The held-out range is two protocol blocks
(:mod:`focalad_rl.evaluation.protocol`): validation 600000:650000 for every choice, test 650000:700000, mined only
with ``--protocol test`` (which appends the run to the test log); ``--protocol BLOCK`` alone mines the block's
first 10 bases. ``--out`` is the scenario file (JSON, format in
:mod:`focalad_rl.evaluation.scenario_file`); the run directory (``runs/mine/<name>``) gets a copy as
``metrics.json``. Prints the attack success rate per scenario with 95 % Wilson intervals.

``--attacker`` picks the search: ``random`` (severity-stratified random search, the one fine-tuning's online pool
uses) or ``cem`` (the cross-entropy method, held out from training); both spend at most ``--budget`` draws per
base episode and stop at the first kept one.

Its config (``--config``/``--set``): ``duration`` (s per episode, ``--set duration=15``, as finetune's),
``certificate`` (the driver that must survive a kept draw: ``lookahead-expert``, the default, or ``search-expert``,
which also escapes by changing lane; ``--set certificate=search-expert``),
``device`` (of a network policy; ``--device`` as every command's) and the ``env:`` section: further env config every
episode (both the policy under test and the certificate) plays in, as finetune's and evaluate's; the file records it
as ``search.env`` (only when not empty) and a replay plays it. The search itself (seeds, budget, workers) is set on
the command line.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from focalad_rl.config import ConfigError, param
from focalad_rl.envs.config import check_env_section
from focalad_rl.envs.registry import ADVERSARIAL
from focalad_rl.evaluation.checkpoint_scoring import tested_weights
from focalad_rl.evaluation.closed_loop import OWN_ENV_KEYS, suite_scenarios
from focalad_rl.evaluation.mining import (
    ATTACKERS,
    CERTIFICATE,
    CERTIFICATES,
    mine,
    parse_seed_range,
    seed_range_of,
)
from focalad_rl.evaluation.policies import policy_from_spec
from focalad_rl.evaluation.protocol import (
    BLOCKS,
    TEST_LOG,
    append_test_log,
    check_mining_seeds,
    git_state,
    log_entry,
)
from focalad_rl.evaluation.scenario_file import scenario_file
from focalad_rl.runs import write_json_atomic

#: ``--out`` names the scenario file, not the run directory (see focalad_rl/cli.py)
OUT_IS_FILE = True
PROTOCOL_BASES = 10  # base seeds per scenario that --protocol alone mines


@dataclass
class MineConfig:
    """``focalad-rl mine``: the search itself is set on the command line; the config holds the episodes' settings."""

    duration: float = param(15.0, low=1.0, high=300.0, doc="s per episode (written to the file as search.duration)")
    certificate: str = param(CERTIFICATE, choices=tuple(CERTIFICATES),
                             doc="privileged driver that must survive a kept draw (search-expert also changes lanes)")
    device: str = param("cpu", choices=("auto", "cpu", "cuda"), doc="device of a network policy")
    env: dict[str, Any] = param(default_factory=dict,  # noqa: RUF009
                                doc="further env config of every mined episode (envs/config.py: reward weights, "
                                    "detection_noise, …), as evaluate's env section; difficulty, duration, "
                                    "adversary, ego_driver and action are set by the search and the policies")

    def __post_init__(self) -> None:
        # the env layer's validator (ConfigError): a typo fails before any model loads or episode runs
        check_env_section(self.env, OWN_ENV_KEYS, "mine")


CONFIG = MineConfig
#: flags that were removed: the CLI refuses them in one line saying what to write (focalad_rl/cli.py)
REMOVED_FLAGS = {"--duration": "--set duration=SECONDS (a config key, as finetune's)"}


def add_arguments(parser) -> None:
    parser.add_argument("--policy", required=True, help="policy to attack: a name, checkpoint or SB3 run directory")
    parser.add_argument("--scenarios", nargs="+", default=["adversarial"], metavar="SCENARIO",
                        help="adversarial scenarios to mine ('adversarial' = all five)")
    parser.add_argument("--base-seeds", metavar="A:B",
                        help="base seeds A … B-1 per scenario (default with --protocol: the block's first "
                             f"{PROTOCOL_BASES})")
    parser.add_argument("--protocol", choices=tuple(BLOCKS),
                        help="mine this protocol block's bases (evaluation/protocol.py); test bases only with "
                             "--protocol test, which appends the run to --test-log")
    parser.add_argument("--test-log", default=TEST_LOG, metavar="JSONL",
                        help="where --protocol test appends who was tested, when and on which commit")
    parser.add_argument("--budget", type=int, default=8, help="candidate draws per base episode (B)")
    parser.add_argument("--workers", type=int, default=1, help="processes (one base episode per task)")
    parser.add_argument("--attacker", choices=ATTACKERS, default="random",
                        help="search: random (the training pool's) or cem (cross-entropy method, held out)")
    parser.add_argument("--certify-all", action="store_true",
                        help="play every draw with the certificate too and search the whole budget (calibration)")


def format_asr_table(asr: dict) -> str:
    """Markdown: attack success rate (%) per scenario with its 95 % Wilson interval and the certificate's
    failures among the draws it played."""
    lines = ["| scenario | attack success (%) | base episodes | draws | certificate failed |", "|---|---:|---:|---:|---:|"]
    for name, row in asr.items():
        low, high = row["ci95"]
        lines.append(f"| {name} | {100 * row['rate']:.1f} [{100 * low:.1f}, {100 * high:.1f}] | {row['n']} | "
                     f"{row['draws']} | {row['certificate_failed']}/{row['certified_draws']} |")
    return "\n".join(lines)


def run(args, config: MineConfig, run_dir) -> int:
    started = git_state() if getattr(args, "protocol", None) == "test" else None  # the commit that runs
    try:  # bad words on the command line: one line, not a traceback
        scenarios = suite_scenarios(args.scenarios)
        if "nominal" in scenarios:
            raise ValueError("--scenarios: nominal has no adversary to mine (use adversarial or "
                             f"{', '.join(ADVERSARIAL)})")
        seeds = _base_seeds(args)
        if args.budget < 1 or args.workers < 1:
            raise ValueError(f"--budget ({args.budget}) and --workers ({args.workers}) must be at least 1")
        policy = policy_from_spec(args.policy, config.device)
    except ValueError as err:
        raise ConfigError(f"mine: {err}") from None
    result = mine(policy, scenarios, seeds, args.budget, config.duration, args.workers, args.certify_all,
                  env=config.env, certificate=config.certificate, attacker=args.attacker)
    search = {"method": args.attacker, "budget": args.budget, "seed_range": seed_range_of(seeds),
              "base_seeds": [seeds[0], seeds[-1] + 1], "scenarios": scenarios, "duration": config.duration,
              "certify_all": bool(args.certify_all), **({"env": dict(config.env)} if config.env else {})}
    data = scenario_file(policy, args.policy, result, search)
    out = Path(args.out) if args.out else run_dir.root / "hard.json"
    write_json_atomic(out, data, strict=True)
    run_dir.write_metrics(data)
    print(f"## attack success rate of {policy.name} at budget {args.budget} ({len(seeds)} base seeds per "
          f"scenario, {data['search']['seed_range']} range, certificate {data['certificate']})\n")
    print(format_asr_table(data["asr"]))
    print(f"\n{len(data['scenarios'])} certified scenarios in {out} ({result['wall_s']:.0f} s)")
    if getattr(args, "protocol", None) == "test":
        who = [{"spec": f"--policy {args.policy}", "name": policy.name, "weights_sha256": tested_weights(policy)}]
        entry = log_entry("mine", who, scenarios, None, len(seeds), out, seeds, state=started)
        print(f"test log: {append_test_log(args.test_log, entry)}")
    return 0


def _base_seeds(args) -> list[int]:
    """The base seeds of ``--base-seeds`` / ``--protocol`` (ValueError, one line, when they disagree)."""
    protocol = getattr(args, "protocol", None)
    if args.base_seeds is None:
        if protocol is None:
            raise ValueError("give --base-seeds A:B or --protocol validation|test")
        low = BLOCKS[protocol].mining[0]
        return list(range(low, low + PROTOCOL_BASES))
    seeds = parse_seed_range(args.base_seeds)
    if protocol is not None:
        check_mining_seeds(protocol, seeds)
    elif BLOCKS["test"].mining[0] <= seeds[-1] and seeds[0] < BLOCKS["test"].mining[1]:
        raise ValueError(f"--base-seeds {args.base_seeds} reach the test block's bases "
                         f"{BLOCKS['test'].mining[0]}:{BLOCKS['test'].mining[1]}: mine them with --protocol test, "
                         "which logs the run")
    return seeds
