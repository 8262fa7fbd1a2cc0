"""FocalAD speed on this CPU: batch-1 forward latency and imitation-training throughput.

    .venv/bin/python benchmarks/model_speed.py [--json] [--checkpoint DIR]

Forward: default model (or ``--checkpoint``'s architecture), eval mode, torch.inference_mode, batch 1, median over --runs calls after --warmup, with
1 and with 2 intra-op threads. Training: forward + full imitation loss + backward + Adam step at batch 64 with 2
threads (and, for reference, 1), median step time → samples/s. Targets: forward ≤ 3 ms (judged at 1 thread, the env-worker setting),
training ≥ 600 samples/s. The scene is full (every agent and lane present), the model's worst case. The load
average is printed too: on a shared machine other processes inflate both numbers.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import time

import torch

from focalad_rl.losses import LossConfig, imitation_loss
from focalad_rl.model import ModelConfig, make_model
from focalad_rl.scene import HISTORY_FRAMES, LANE_POINTS, MOTION_STEPS, PLAN_STEPS, POLICY_DT, empty_scene

FORWARD_TARGET_MS = 3.0
TRAIN_TARGET_SAMPLES_PER_S = 600.0


def full_scene(batch: int, seed: int = 0):
    """Every agent and lane present, highway-like values (m, m/s), futures for the loss."""
    g = torch.Generator().manual_seed(seed)
    s = empty_scene((batch,), with_data=True)
    n = s["agents"].shape[1]
    t_hist = (torch.arange(HISTORY_FRAMES) - (HISTORY_FRAMES - 1)) * POLICY_DT
    s["ego_hist"][..., 0] = 25.0 * t_hist
    s["ego_hist"][..., 2] = 1.0
    s["ego_hist"][..., 4] = 25.0
    s["ego_hist"][..., 6:8] = torch.tensor([5.0, 2.0])
    s["ego_status"][:] = torch.tensor([25.0, 0.0, 0.0, 0.0, 0.0, 30.0])
    x0 = torch.rand(batch, n, 1, generator=g) * 100 - 50
    rel_v = torch.randn(batch, n, 1, generator=g) * 3
    s["agents"][..., 0] = x0 + rel_v * t_hist
    s["agents"][..., 1] = torch.randint(-1, 2, (batch, n, 1), generator=g) * 4.0
    s["agents"][..., 2] = 1.0
    s["agents"][..., 4] = rel_v
    s["agents"][..., 6:8] = torch.tensor([5.0, 2.0])
    s["agents_valid"][:] = True
    s["agents_future"][..., 0] = x0 + rel_v * torch.arange(1, MOTION_STEPS + 1) * POLICY_DT
    s["agents_future"][..., 1] = s["agents"][:, :, -1:, 1]
    s["agents_future_valid"][:] = True
    s["ego_future"][..., 0] = 25.0 * torch.arange(1, PLAN_STEPS + 1) * POLICY_DT
    s["ego_future_valid"][:] = True
    s["map"][..., 0] = torch.linspace(-50, 100, LANE_POINTS)
    s["map"][..., 1] = (torch.arange(s["map"].shape[1]) * 4.0 - 10.0)[:, None]
    s["map"][..., 2] = 1.0
    s["map_valid"][:] = True
    s["critical"][:, 0] = 1.0
    return s


def forward_latency_ms(config: ModelConfig, threads: int, runs: int, warmup: int) -> tuple[float, float]:
    """(median, fastest) wall time of one batch-1 forward, ms."""
    torch.set_num_threads(threads)
    model = make_model(config).eval()
    scene = full_scene(1)
    times = []
    with torch.inference_mode():
        for i in range(warmup + runs):
            start = time.perf_counter()
            model(scene)
            if i >= warmup:
                times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e3, min(times) * 1e3


def train_samples_per_s(config: ModelConfig, threads: int, batch: int, steps: int, warmup: int) -> float:
    torch.set_num_threads(threads)
    model = make_model(config).train()
    optimizer = torch.optim.Adam(model.parameters(), lr=3e-4, foreach=True)
    scene = full_scene(batch)
    loss_config = LossConfig()
    times = []
    for i in range(warmup + steps):
        start = time.perf_counter()
        loss = imitation_loss(model(scene), scene, loss_config)["total"]
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        if i >= warmup:
            times.append(time.perf_counter() - start)
    return batch / statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", help="time this checkpoint's architecture instead of the default")
    parser.add_argument("--json", action="store_true", help="print one JSON line")
    parser.add_argument("--runs", type=int, default=200, help="timed forward calls per thread setting")
    parser.add_argument("--warmup", type=int, default=30)
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--train-steps", type=int, default=20)
    args = parser.parse_args()

    torch.manual_seed(0)
    config = ModelConfig()
    if args.checkpoint:  # the architecture of a trained checkpoint (weights do not change the timing)
        from focalad_rl.checkpoint import read_checkpoint_info
        from focalad_rl.config import load_config_dict

        config = load_config_dict(ModelConfig, read_checkpoint_info(args.checkpoint)["model"])
    forward_1, fastest_1 = forward_latency_ms(config, 1, args.runs, args.warmup)
    forward_2, _ = forward_latency_ms(config, 2, args.runs, args.warmup)
    train = train_samples_per_s(config, 2, args.batch, args.train_steps, warmup=3)
    # one thread too: two OpenMP threads collapse when another process holds a core
    train_1 = train_samples_per_s(config, 1, args.batch, args.train_steps, warmup=3)
    result = {
        "forward_ms_1thread": round(forward_1, 3),
        "forward_ms_1thread_fastest": round(fastest_1, 3),
        "forward_ms_2threads": round(forward_2, 3),
        "train_samples_per_s_2threads": round(train, 1),
        "train_samples_per_s_1thread": round(train_1, 1),
        "train_batch": args.batch,
        "forward_target_ms": FORWARD_TARGET_MS,
        "train_target_samples_per_s": TRAIN_TARGET_SAMPLES_PER_S,
        "forward_target_met": forward_1 <= FORWARD_TARGET_MS,
        "train_target_met": train >= TRAIN_TARGET_SAMPLES_PER_S,
        "parameters": sum(p.numel() for p in make_model(config).parameters()),
        "checkpoint": args.checkpoint,
        "model": dataclasses.asdict(config),
        "optimizer": "Adam(foreach=True)",
        "torch": torch.__version__,
        "cpu_count": os.cpu_count(),
        "loadavg_1min": round(os.getloadavg()[0], 2),
    }
    if args.json:
        print(json.dumps(result))
        return
    ok = {True: "met", False: "NOT met"}
    print(f"forward, batch 1: {forward_1:.3f} ms (1 thread; fastest {fastest_1:.3f}), {forward_2:.3f} ms (2 threads); "
          f"target <= {FORWARD_TARGET_MS} ms {ok[result['forward_target_met']]}")
    print(f"training, batch {args.batch}: {train:.0f} samples/s (2 threads), {train_1:.0f} (1 thread); "
          f"target >= {TRAIN_TARGET_SAMPLES_PER_S:.0f} at 2 threads {ok[result['train_target_met']]}")
    print(f"{result['parameters']} parameters; load average {result['loadavg_1min']} on {os.cpu_count()} CPUs")


if __name__ == "__main__":
    main()
