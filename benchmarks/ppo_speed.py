"""Whole-loop PPO throughput: our torchrl fine-tuning vs what a user would run today, side by side in one run.

Runs on the adversarial mixture with the same env-step budget and the same number of envs, one after the other
in this process (so they share the machine's state), each timed over collection + updates:

* ``focalad``: ``focalad-rl finetune`` with ``configs/finetune.yaml`` or ``--config`` (frozen FocalAD, refinement
  head and critic, exact fast simulation), one process (``ppo.collector=single``);
* ``focalad:<recipe>``: the same for every further ``--config`` recipe, e.g. the scene-only head and the
  end-to-end recipe beside the head recipe (``ratio_vs_first`` in the summary: its speed over the first's);
* ``focalad_multisync``: the first recipe with ``ppo.collector=multisync`` over ``--workers`` processes (both
  cores; ``--workers 1`` skips it);
* ``sb3_fast``: stable-baselines3 PPO, MlpPolicy on the flattened scene, on the same fast simulation;
* ``sb3_stock`` (``--stock``): the same SB3 run on **stock** highway-env code (slow: ~17 frames/s here).

    .venv/bin/python benchmarks/ppo_speed.py --frames 8192 --envs 4 --json
    .venv/bin/python benchmarks/ppo_speed.py --frames 8192 --workers 1 --repeats 3 --json \
        --config configs/finetune_safe.yaml configs/finetune_scene.yaml configs/finetune_e2e.yaml

Prints one JSON line per run and a summary line with ``ratio_vs_sb3_fast`` of the faster FocalAD run (target
>= 1.0, and >= 150 frames/s). Medians over ``--repeats`` runs. The FocalAD runs use the shipped batch
(4096 frames, minibatch 256) when ``--frames`` allows two batches; their frames/s is the loop's own, without the
held-out evaluation fine-tuning runs at its end (not PPO throughput).
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

from _common import repo_path


def run_focalad(frames: int, envs: int, init: str, workdir: Path, workers: int = 1,
                config_file: str = "configs/finetune.yaml") -> float:
    from focalad_rl.algos.finetune import FinetuneConfig, finetune
    from focalad_rl.config import load_config
    from focalad_rl.runs import make_run_dir

    envs = envs if envs % workers == 0 else envs * workers  # each worker steps an equal share of the envs
    per_batch = min(4096, frames // 2 // envs * envs or frames)
    collector = ["ppo.collector=single"] if workers == 1 else ["ppo.collector=multisync", f"ppo.num_workers={workers}"]
    config = load_config(FinetuneConfig, repo_path(config_file), [
        f"ppo.total_frames={frames}", f"ppo.frames_per_batch={per_batch}", f"ppo.num_envs={envs}",
        f"ppo.minibatch_size={min(256, per_batch)}", "ppo.critic_warmup_iters=0", "progress=false",
        "checkpoint_every=1000", "ppo.eval_every=0", "ppo.eval_episodes=1", *collector])
    metrics = finetune(config, make_run_dir("bench", out=workdir / f"focalad-{time.time_ns()}"), init=init)
    return metrics["frames_per_s"]  # measured before the final evaluation


def run_sb3(frames: int, envs: int, fast: bool, workdir: Path) -> float:
    from focalad_rl.algos.sb3_baseline import SB3BaselineConfig, train_sb3_baseline
    from focalad_rl.config import load_config

    config = load_config(SB3BaselineConfig, None, [
        f"total_steps={frames}", f"n_envs={envs}", f"fast_simulation={str(fast).lower()}", "evaluate=false",
        f"n_steps={max(frames // envs // 2, 8)}", "threads=1"])
    start = time.perf_counter()
    train_sb3_baseline(config, workdir / f"sb3-{fast}-{time.time_ns()}")
    return frames / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=2048, help="env decisions per run")
    parser.add_argument("--envs", type=int, default=4)
    parser.add_argument("--workers", type=int, default=2, help="processes of the multisync FocalAD run")
    parser.add_argument("--stock", action="store_true", help="also time SB3 on stock highway-env (slow)")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--init", default="pretrained/focalad-highway")
    parser.add_argument("--config", nargs="+", default=["configs/finetune.yaml"],
                        help="fine-tuning recipes timed, e.g. configs/finetune_safe.yaml (pool, anchor and imitation "
                             "term included); the first is also timed multisync")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    extra = {f"focalad:{Path(c).stem}": c for c in args.config[1:]}
    results = {"focalad": [], **{k: [] for k in extra}, "sb3_fast": [],
               **({"focalad_multisync": []} if args.workers > 1 else {}), **({"sb3_stock": []} if args.stock else {})}
    init = repo_path(args.init)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for _ in range(args.repeats):  # interleaved, so load drift hits every run alike
            results["focalad"].append(run_focalad(args.frames, args.envs, init, work, config_file=args.config[0]))
            for name, config_file in extra.items():
                results[name].append(run_focalad(args.frames, args.envs, init, work, config_file=config_file))
            results["sb3_fast"].append(run_sb3(args.frames, args.envs, True, work))
            if args.workers > 1:
                results["focalad_multisync"].append(run_focalad(args.frames, args.envs, init, work, args.workers,
                                                                config_file=args.config[0]))
            if args.stock:
                results["sb3_stock"].append(run_sb3(args.frames, args.envs, False, work))
    medians = {k: statistics.median(v) for k, v in results.items()}
    for name, values in results.items():
        print(json.dumps({"run": name, "frames_per_s": medians[name], "repeats": values, "frames": args.frames,
                          "envs": args.envs, **({"workers": args.workers} if name == "focalad_multisync" else {}),
                          **({"config": extra.get(name, args.config[0])} if name.startswith("focalad") else {})}))
    best = max(medians["focalad"], medians.get("focalad_multisync", 0.0))
    summary = {"summary": True, "ratio_vs_sb3_fast": best / medians["sb3_fast"],
               "ratio_single_vs_sb3_fast": medians["focalad"] / medians["sb3_fast"], "best_frames_per_s": best,
               "target_ratio": 1.0, "target_frames_per_s": 150.0}
    for name in extra:
        summary[f"ratio_vs_first:{name.split(':', 1)[1]}"] = medians[name] / medians["focalad"]
        summary[f"ratio_vs_sb3_fast:{name.split(':', 1)[1]}"] = medians[name] / medians["sb3_fast"]
    if args.stock:
        summary["ratio_vs_sb3_stock"] = best / medians["sb3_stock"]
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
