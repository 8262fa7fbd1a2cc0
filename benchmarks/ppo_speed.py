"""Whole-loop PPO throughput: our torchrl fine-tuning vs what a user would run today, side by side in one run.

Three runs on the adversarial mixture with the same env-step budget and the same number of envs, one after the
other in this process (so they share the machine's state), each timed over collection + updates:

* ``focalad``: ``focalad-rl finetune`` (frozen FocalAD, refinement head and critic, exact fast simulation);
* ``sb3_stock``: stable-baselines3 PPO, MlpPolicy on the flattened scene, **stock** highway-env code;
* ``sb3_fast``: the same SB3 run on our fast simulation, separating the simulator's share of the speed-up.

    .venv/bin/python benchmarks/ppo_speed.py --frames 2048 --envs 2 --json

Prints one JSON line per run and a summary line with ``ratio_vs_sb3_stock`` (target >= 2) and
``ratio_vs_sb3_fast``. Medians over ``--repeats`` runs. The FocalAD run is ``configs/finetune.yaml`` at this
budget; its frames/s is the loop's own (collection + updates), without the held-out evaluation fine-tuning runs
at its end (``ppo.eval_episodes`` episodes per scenario, two policies: not PPO throughput).
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

from _common import repo_path


def run_focalad(frames: int, envs: int, init: str, workdir: Path) -> float:
    from focalad_rl.algos.finetune import FinetuneConfig, finetune
    from focalad_rl.config import load_config
    from focalad_rl.runs import make_run_dir

    per_batch = min(512, frames)
    config = load_config(FinetuneConfig, repo_path("configs/finetune.yaml"), [
        f"ppo.total_frames={frames}", f"ppo.frames_per_batch={per_batch}", f"ppo.num_envs={envs}",
        f"ppo.minibatch_size={min(64, per_batch)}", "ppo.critic_warmup_iters=0", "progress=false",
        "checkpoint_every=1000", "ppo.eval_every=0", "ppo.eval_episodes=1"])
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
    parser.add_argument("--envs", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--init", default="pretrained/focalad-highway")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    results = {"focalad": [], "sb3_stock": [], "sb3_fast": []}
    init = repo_path(args.init)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for _ in range(args.repeats):  # interleaved, so load drift hits all three alike
            results["sb3_stock"].append(run_sb3(args.frames, args.envs, False, work))
            results["focalad"].append(run_focalad(args.frames, args.envs, init, work))
            results["sb3_fast"].append(run_sb3(args.frames, args.envs, True, work))
    medians = {k: statistics.median(v) for k, v in results.items()}
    for name, values in results.items():
        print(json.dumps({"run": name, "frames_per_s": medians[name], "repeats": values, "frames": args.frames,
                          "envs": args.envs}))
    print(json.dumps({"summary": True, "ratio_vs_sb3_stock": medians["focalad"] / medians["sb3_stock"],
                      "ratio_vs_sb3_fast": medians["focalad"] / medians["sb3_fast"],
                      "sb3_fast_over_stock": medians["sb3_fast"] / medians["sb3_stock"], "target": 2.0}))


if __name__ == "__main__":
    main()
