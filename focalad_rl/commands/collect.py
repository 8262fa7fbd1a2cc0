"""``focalad-rl collect``: roll out the privileged expert and write the dataset.

The collection: :mod:`focalad_rl.data.collect`.

    focalad-rl collect --out data/expert
    focalad-rl collect --out /tmp/tiny --set nominal_train.episodes=4 --set workers=1

Exit status 2 on a dataset error.
"""

from __future__ import annotations

import sys

from focalad_rl.data.collect import collect
from focalad_rl.data.config import CollectConfig
from focalad_rl.data.shards import DatasetError

CONFIG = CollectConfig


def run(args, config: CollectConfig, run_dir) -> int:
    """Collect into the run directory and write ``metrics.json``."""
    try:
        out = collect(config, run_dir.root)
    except DatasetError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    metrics = {"wall_s": round(out["wall_s"], 2), "episodes": out["episodes"], "workers": config.workers,
               "splits": {name: {"num_samples": s["num_samples"], "num_episodes": s["num_episodes"],
                                 "rolled_out": len(s["episodes"]),
                                 "survived": sum(e["survived"] for e in s["episodes"])}
                          for name, s in out["splits"].items()}}
    run_dir.write_metrics(metrics)
    for name, s in metrics["splits"].items():
        print(f"{name}: {s['num_samples']} samples from {s['num_episodes']}/{s['rolled_out']} episodes "
              f"(expert survived {s['survived']})")
    print(f"dataset: {run_dir.root} ({out['wall_s']:.1f} s, {config.workers} workers)")
    return 0
