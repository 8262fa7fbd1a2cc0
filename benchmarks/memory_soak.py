"""Memory soak: resident memory of a long PPO fine-tune, and its trend in MB/min (a leak shows as a slope).

Runs ``focalad-rl finetune`` in this process for ``--minutes`` (default 30), sampling the resident set size every
``--interval`` seconds (psutil when installed, else ``VmRSS`` from /proc/self/status), then stops the run the way
an operator would (SIGTERM → checkpoint) and prints one JSON line: start/end/max RSS and the least-squares slope
over the samples after the first ``--settle`` fraction of the run (allocator and env caches fill first).

With the default single-process collector every env lives in this process, so its RSS covers them; with
``--set ppo.collector=multisync`` the spawned workers are not counted.

    .venv/bin/python benchmarks/memory_soak.py                       # 30 min, pretrained/focalad-highway if any
    .venv/bin/python benchmarks/memory_soak.py --minutes 1 --interval 2 --tiny --set duration=3.0
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path

from _common import repo_path


def resident_mb() -> tuple[float, str]:
    """This process's resident set size in MB, and where it was read from."""
    try:
        import psutil

        return psutil.Process().memory_info().rss / 2**20, "psutil"
    except ImportError:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024, "/proc/self/status"
    raise RuntimeError("no way to read resident memory on this platform (install psutil)")


def least_squares_slope(times: list[float], values: list[float]) -> float:
    """Slope of the best straight line through (times, values); 0 with fewer than two points."""
    n = len(times)
    if n < 2:
        return 0.0
    mean_t, mean_v = sum(times) / n, sum(values) / n
    var = sum((t - mean_t) ** 2 for t in times)
    return sum((t - mean_t) * (v - mean_v) for t, v in zip(times, values)) / var if var > 0 else 0.0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=30.0, help="how long to fine-tune")
    parser.add_argument("--interval", type=float, default=10.0, help="seconds between RSS samples")
    parser.add_argument("--settle", type=float, default=0.1, help="fraction of the run left out of the slope")
    parser.add_argument("--init", help="pretrained checkpoint (default pretrained/focalad-highway, else random)")
    parser.add_argument("--tiny", action="store_true", help="a random tiny model (hidden 16) when --init is absent")
    parser.add_argument("--set", dest="overrides", action="append", default=[], help="finetune config override")
    parser.add_argument("--out", help="run directory (default: a temp dir, removed afterwards)")
    args = parser.parse_args(argv)

    from focalad_rl.algos.finetune import FinetuneConfig, finetune
    from focalad_rl.checkpoint import save_checkpoint
    from focalad_rl.config import load_config
    from focalad_rl.model import FocalAD, ModelConfig
    from focalad_rl.runs import make_run_dir

    scratch = tempfile.TemporaryDirectory(prefix="memory-soak-")
    shipped = repo_path("pretrained/focalad-highway")
    init = args.init or (shipped if Path(shipped).is_dir() else None)
    if init is None:  # a random network leaks (or not) exactly like a trained one
        model = ModelConfig(hidden_dim=16, heads=2, encoder_layers=1) if args.tiny else ModelConfig()
        init = str(save_checkpoint(Path(scratch.name) / "init", FocalAD(model)))
    defaults = ["progress=false", "ppo.total_frames=1000000000", "checkpoint_every=1000000"]
    config = load_config(FinetuneConfig, None, [*defaults, *args.overrides])
    run_dir = make_run_dir("finetune", out=args.out or Path(scratch.name) / "run")

    samples: list[tuple[float, float]] = []
    source = resident_mb()[1]
    started = time.monotonic()
    done = threading.Event()

    def sample() -> None:
        while not done.is_set():
            samples.append((time.monotonic() - started, resident_mb()[0]))
            if time.monotonic() - started >= args.minutes * 60:
                os.kill(os.getpid(), signal.SIGTERM)  # the loop's graceful stop: checkpoint, then return
                return
            done.wait(args.interval)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    try:
        metrics = finetune(config, run_dir, init=init)
    finally:
        done.set()
        sampler.join(timeout=args.interval + 5)
    samples.append((time.monotonic() - started, resident_mb()[0]))
    settle = args.settle * samples[-1][0]
    kept = [(t, v) for t, v in samples if t >= settle] or samples
    slope = least_squares_slope([t / 60 for t, _ in kept], [v for _, v in kept])
    print(json.dumps({
        "benchmark": "memory_soak", "minutes": round(samples[-1][0] / 60, 3), "samples": len(samples),
        "slope_samples": len(kept), "rss_source": source, "rss_start_mb": round(samples[0][1], 1),
        "rss_end_mb": round(samples[-1][1], 1), "rss_max_mb": round(max(v for _, v in samples), 1),
        "slope_mb_per_min": round(slope, 3), "frames": metrics["frames"], "iterations": metrics["iterations"],
        "stopped": metrics.get("stopped", ""), "init": init,
    }))
    scratch.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
