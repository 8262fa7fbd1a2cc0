"""``focalad-rl demo`` (what ``make demo`` runs): the whole job, small, on the shipped checkpoint.

1. check that the shipped pretrained checkpoint exists (``pretrained/focalad-highway``); if not, say so, say
   how to make it, and stop with a non-zero exit: the demo never stands in a checkpoint it did not get;
2. collect a small expert dataset (``nominal-train`` for the imitation term, held-out ``nominal-val`` and
   ``adversarial-val`` for open loop);
3. fine-tune briefly with PPO in the adversarial mixture (a tiny frame budget: a smoke run, not a result);
4. evaluate before and after (open loop, closed loop on held-out seeds with the expert and constant-velocity
   references, plus the shipped fine-tuned checkpoint ``pretrained/focalad-highway-ppo`` when it exists) and
   write the report; print where it is.

Budgets live in :class:`DemoConfig` (``configs/demo.yaml``): ``budgets.full`` is sized for at most 10 minutes
on 2 CPU cores, ``budgets.quick`` (``--quick``) for at most 3. Outputs go under the run directory
(``runs/demo/<timestamp>/`` or ``--out``): ``data/``, ``finetune/``, ``report/`` and the evaluation cache
``cache/``. The demo runs from any directory: a relative ``pretrained`` / ``baselines`` path is looked up in the
working directory first, then in the repository the package was installed from (where ``pretrained/`` ships);
a relative ``cache_dir`` lies inside the run directory.
"""

from __future__ import annotations

import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from focalad_rl.algos.finetune import OWN_ENV_KEYS as FINETUNE_ENV_KEYS
from focalad_rl.algos.finetune import FinetuneConfig, finetune
from focalad_rl.algos.ppo_config import PPOConfig
from focalad_rl.checkpoint import WEIGHTS, CheckpointError, read_checkpoint_info
from focalad_rl.config import param
from focalad_rl.data.collect import collect
from focalad_rl.data.config import OWN_ENV_KEYS as COLLECT_ENV_KEYS
from focalad_rl.data.config import CollectConfig
from focalad_rl.envs.config import check_env_section
from focalad_rl.evaluation.closed_loop import OWN_ENV_KEYS as CLOSED_LOOP_ENV_KEYS
from focalad_rl.process_setup import headless_display
from focalad_rl.report.build import ReportConfig, build_report
from focalad_rl.runs import make_run_dir

#: the env keys one of the demo's stages sets itself (collect, finetune, the report's closed loop), refused in env:
OWN_ENV_KEYS = tuple(dict.fromkeys((*COLLECT_ENV_KEYS, *FINETUNE_ENV_KEYS, *CLOSED_LOOP_ENV_KEYS)))

MISSING_CHECKPOINT = """\
focalad-rl demo: the shipped checkpoint {path} is missing ({why}).
The demo fine-tunes that checkpoint and will not make one up, so nothing was run. To create it:
    focalad-rl collect --out data/highway
    focalad-rl pretrain --set data=data/highway --out runs/pretrain/focalad
    cp -r runs/pretrain/focalad/checkpoints/last {path}
or point the demo at another checkpoint: focalad-rl demo --set pretrained=DIR"""


@dataclass
class Budget:
    """How much work one demo does. The defaults are the full demo's (``budgets.full``, at most 10 minutes);
    ``budgets.quick`` (``--quick``, at most 3 minutes) is :func:`quick_budget`."""

    minutes: float = param(10.0, low=0.5, high=600.0, doc="the time promised up front (2 CPU cores)")
    train_episodes: int = param(24, low=1, high=10_000, doc="nominal-train expert episodes (the report's dataset)")
    val_episodes: int = param(6, low=1, high=10_000, doc="held-out nominal-val episodes (open loop)")
    adversarial_val_episodes: int = param(10, low=1, high=10_000, doc="held-out adversarial-val episodes")
    episode_duration: float = param(12.0, low=6.5, high=300.0, doc="s per collected episode")
    finetune_frames: int = param(1024, low=1, high=10_000_000, doc="PPO decisions in total")
    frames_per_batch: int = param(256, low=1, high=1_000_000, doc="PPO decisions per batch")
    minibatch_size: int = param(64, low=1, high=1_000_000, doc="frames per gradient step")
    epochs: int = param(2, low=1, high=100, doc="passes over each batch")
    critic_warmup_iters: int = param(1, low=0, high=1000, doc="first batches that train only the critic")
    finetune_duration: float = param(10.0, low=1.0, high=300.0, doc="s per training episode")
    closed_loop_episodes: int = param(6, low=1, high=10_000, doc="held-out episodes per scenario")
    closed_loop_duration: float = param(15.0, low=1.0, high=300.0, doc="s per closed-loop episode")


def quick_budget() -> Budget:
    """``focalad-rl demo --quick``: at most 3 minutes."""
    return Budget(minutes=3.0, train_episodes=6, val_episodes=2, adversarial_val_episodes=5, episode_duration=8.0,
                  finetune_frames=128, frames_per_batch=64, minibatch_size=32, epochs=1, finetune_duration=8.0,
                  closed_loop_episodes=2, closed_loop_duration=10.0)


@dataclass
class Budgets:
    full: Budget = field(default_factory=Budget)
    quick: Budget = field(default_factory=quick_budget)


@dataclass
class DemoConfig:
    """``focalad-rl demo``: which shipped checkpoints, and the two budgets."""

    quick: bool = param(False, doc="use budgets.quick (the ≤3 minute variant)")
    seed: int = param(0, low=0, high=99_999, doc="PPO seed; closed-loop episodes use seeds 500000 + seed ..")
    pretrained: str = param("pretrained/focalad-highway", doc="shipped checkpoint to fine-tune (required)")
    baselines: dict[str, str] = param(  # noqa: RUF009
        default_factory=lambda: {"focalad-highway-ppo": "pretrained/focalad-highway-ppo"},
        doc="shipped checkpoints shown beside the brief run when they exist (name: directory)")
    workers: int = param(2, low=1, high=64, doc="processes for collection and closed loop")
    threads: int = param(2, low=1, high=256, doc="torch CPU threads for fine-tuning and open loop")
    device: str = param("auto", choices=("auto", "cpu", "cuda"),
                        doc="fine-tuning and open-loop device; auto = cuda when available")
    num_envs: int = param(2, low=1, high=64, doc="parallel fine-tuning envs")
    cache_dir: str = param("cache", doc="report evaluation cache, relative to the run directory (a rerun "
                                        "into the same --out reuses 'before')")
    progress: bool = param(True, doc="progress bars for collection and fine-tuning")
    budgets: Budgets = field(default_factory=Budgets)
    env: dict[str, Any] = param(default_factory=dict,  # noqa: RUF009
                                doc="further env config of every env the demo builds (collection, fine-tuning, "
                                    "the report's closed loop and replays), given to each stage's own env "
                                    "section; the keys any stage sets itself are refused")

    def __post_init__(self) -> None:
        # the env layer's validator (ConfigError): a typo fails before any model loads or episode runs
        check_env_section(self.env, OWN_ENV_KEYS, "demo")


CONFIG = DemoConfig


def add_arguments(parser) -> None:
    parser.add_argument("--quick", action="store_true",
                        help="the ≤3 minute variant (same as --set quick=true)")


def run(args, config: DemoConfig, run_dir) -> int:
    if getattr(args, "quick", False):
        config.quick = True
    budget = config.budgets.quick if config.quick else config.budgets.full
    print(f"focalad-rl demo{' --quick' if config.quick else ''}: collect → fine-tune → evaluate → report, "
          f"about {budget.minutes:g} minutes at most on 2 CPU cores. Outputs: {run_dir.root}", flush=True)
    config.pretrained = str(shipped_path(config.pretrained))
    config.baselines = {name: str(shipped_path(path)) for name, path in config.baselines.items()}
    config.cache_dir = str(Path(run_dir.root) / config.cache_dir)  # absolute stays absolute
    problem = missing_checkpoint(config.pretrained)
    if problem:
        print(MISSING_CHECKPOINT.format(path=config.pretrained, why=problem), file=sys.stderr)
        return 2
    baselines = {name: path for name, path in config.baselines.items() if not missing_checkpoint(path)}
    for name, path in config.baselines.items():
        if name not in baselines:
            print(f"  (not shown: {name}, no checkpoint at {path})", flush=True)
    progress = StageProgress(4, budget.minutes)
    root = Path(run_dir.root)
    episodes = budget.train_episodes + budget.val_episodes + budget.adversarial_val_episodes
    with progress.stage("collect", f"{episodes} expert episodes"):
        data = collect_data(config, budget, root / "data")
    with progress.stage("fine-tune", f"{budget.finetune_frames} PPO decisions from {config.pretrained}"):
        finetuned = finetune_briefly(config, budget, data, root / "finetune")
    closed_loop = f"{budget.closed_loop_episodes} episodes per scenario"
    with progress.stage("evaluate + report", f"open loop, closed loop ({closed_loop}), figures"):
        metrics = write_report(config, budget, data, finetuned, baselines, root / "report")
    with progress.stage("summary", "headline findings"):
        for finding in metrics["findings"][:3]:
            print(f"  {finding['text']}")
        print(f"  (a {budget.finetune_frames}-decision fine-tune is a smoke run of the pipeline, not a "
              "result)")
    print(f"report: {root / 'report' / 'index.html'} (also report.md and metrics.json beside it)")
    progress.finish()
    return 0


#: the repository the package runs from (an editable install): ``pretrained/`` ships there
REPO_ROOT = Path(__file__).resolve().parents[2]


def shipped_path(path: str | Path) -> Path:
    """``path`` as given when absolute or present under the working directory; else the same relative path
    inside :data:`REPO_ROOT` when that exists (the shipped checkpoints, from any working directory); else
    ``path`` unchanged, so the "missing" message names what was asked for."""
    path = Path(path)
    if path.is_absolute() or path.exists() or not (REPO_ROOT / path).exists():
        return path
    return REPO_ROOT / path


def missing_checkpoint(path: str | Path) -> str | None:
    """Why ``path`` is not a usable checkpoint directory, or ``None`` when it is."""
    path = Path(path)
    if not path.is_dir():
        return "no such directory"
    try:
        read_checkpoint_info(path)
    except CheckpointError as err:
        return str(err)
    return None if (path / WEIGHTS).is_file() else f"no {WEIGHTS} in it"


def collect_data(config: DemoConfig, budget: Budget, root: Path) -> Path:
    """The small expert dataset: the usual split seeds, so validation stays disjoint from training."""
    collect_config = CollectConfig(episode_duration=budget.episode_duration, workers=config.workers,
                                   progress=config.progress, env=dict(config.env))
    collect_config.nominal_train.episodes = budget.train_episodes
    collect_config.nominal_val.episodes = budget.val_episodes
    collect_config.adversarial_val.episodes = budget.adversarial_val_episodes
    collect(collect_config, root)
    return root


def finetune_briefly(config: DemoConfig, budget: Budget, data: Path, out: Path) -> Path:
    """PPO from ``config.pretrained`` for ``budget.finetune_frames``; returns the fine-tuned checkpoint."""
    per_batch = min(budget.frames_per_batch, budget.finetune_frames)  # PPOConfig refuses batch > total
    # eval_every=0, eval_episodes=1: one held-out evaluation at the end, the report scores the checkpoint anyway
    ppo = PPOConfig(total_frames=budget.finetune_frames, frames_per_batch=per_batch,
                    minibatch_size=min(budget.minibatch_size, per_batch), epochs=budget.epochs,
                    critic_warmup_iters=budget.critic_warmup_iters, num_envs=config.num_envs,
                    eval_every=0, eval_episodes=1, seed=config.seed)
    finetune_config = FinetuneConfig(duration=budget.finetune_duration, ppo=ppo,
                                     checkpoint_every=10**6, threads=config.threads, device=config.device,
                                     progress=config.progress, env=dict(config.env))
    run_dir = make_run_dir("finetune", out=out)
    run_dir.save_config(finetune_config)
    finetune(finetune_config, run_dir, init=config.pretrained)
    return run_dir.checkpoints / "last"


def write_report(config: DemoConfig, budget: Budget, data: Path, finetuned: Path, baselines: dict[str, str],
                 out: Path) -> dict:
    """``focalad-rl report`` on before = the shipped checkpoint, after = the brief run."""
    report = ReportConfig(title="focalad-rl demo: before vs after a brief PPO fine-tune",
                          threads=config.threads, device=config.device, cache_dir=config.cache_dir,
                          env=dict(config.env))
    report.closed_loop.episodes_per_scenario = budget.closed_loop_episodes
    report.closed_loop.duration = budget.closed_loop_duration
    report.closed_loop.workers = config.workers
    report.closed_loop.seed_base += config.seed

    command = f"focalad-rl demo{' --quick' if config.quick else ''} (report stage)"
    with headless_display():  # the replayed episodes render through pygame/SDL
        return build_report(config.pretrained, str(finetuned), baselines, str(data),
                            str(finetuned.parent.parent), out, report, command)


class StageProgress:
    """Numbered stage lines with the elapsed time ("[2/4] fine-tune: done in 41 s")."""

    def __init__(self, stages: int, minutes: float):
        self.stages, self.minutes = stages, minutes
        self.index = 0
        self.started = time.perf_counter()

    @contextmanager
    def stage(self, name: str, detail: str):
        self.index += 1
        print(f"[{self.index}/{self.stages}] {name}: {detail} (elapsed {self._clock()})", flush=True)
        start = time.perf_counter()
        yield
        print(f"[{self.index}/{self.stages}] {name}: done in {time.perf_counter() - start:.0f} s", flush=True)

    def finish(self) -> None:
        spent = time.perf_counter() - self.started
        over = "" if spent <= 60 * self.minutes else f" (over the {self.minutes:g}-minute budget)"
        print(f"demo finished in {self._clock()}{over}", flush=True)

    def _clock(self) -> str:
        seconds = int(time.perf_counter() - self.started)
        return f"{seconds // 60}:{seconds % 60:02d}"
