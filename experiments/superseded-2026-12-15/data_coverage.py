"""How much of a training split shows the expert close behind a leader or braking: the coverage that decides
whether an imitation planner can learn car following (experiments/superseded-2026-12-15/copycat.md).

    .venv/bin/python experiments/superseded-2026-12-15/data_coverage.py data/highway data/highway-mixed --split nominal-train

Per dataset, one JSON line: samples; percentiles of ``brake_m`` = (3 s of constant velocity) - (the expert's
3 s ego future), in m (positive = the expert slowed down); the share of samples with ``brake_m`` > 2 m and > 5 m;
the share whose nearest in-lane agent ahead (centre within 2 m of the ego's axis) is closer than 20 m and 30 m.
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def coverage(root: str, split: str) -> dict:
    from focalad_rl.data import load_split

    data = load_split(root, split)
    future_x = data["ego_future"][:, -1, 0].numpy()
    speed = data["ego_status"][:, 0].numpy()
    brake = 3.0 * speed - future_x
    now, valid = data["agents"][:, :, -1].numpy(), data["agents_valid"][:, :, -1].numpy()
    in_lane = valid & (np.abs(now[..., 1]) < 2.0) & (now[..., 0] > 0)
    gap = np.where(in_lane, now[..., 0], np.inf).min(axis=1)
    return {"data": root, "split": split, "samples": len(speed),
            "brake_m_percentiles": {str(p): round(float(v), 2) for p, v in
                                    zip((1, 5, 50, 95, 99), np.percentile(brake, [1, 5, 50, 95, 99]))},
            "share_brake_over_2m": round(float((brake > 2).mean()), 4),
            "share_brake_over_5m": round(float((brake > 5).mean()), 4),
            "share_lead_within_20m": round(float((gap < 20).mean()), 4),
            "share_lead_within_30m": round(float((gap < 30).mean()), 4)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("datasets", nargs="+")
    parser.add_argument("--split", default="nominal-train")
    args = parser.parse_args()
    for root in args.datasets:
        print(json.dumps(coverage(root, args.split)))


if __name__ == "__main__":
    main()
