"""``focalad-rl dagger``: on-policy imitation rounds (the loop: :mod:`focalad_rl.algos.dagger`).
"""

from __future__ import annotations

from focalad_rl.algos.dagger import DaggerConfig, dagger

CONFIG = DaggerConfig


def run(args, config: DaggerConfig, run_dir) -> int:
    metrics = dagger(config, run_dir)
    for stats in metrics["rounds"]:
        print(f"round {stats.get('round')}: {stats.get('samples')} samples, driver survived "
              f"{100 * stats.get('driver_survival', float('nan')):.0f}%")
    print(f"dagger: checkpoint {metrics['checkpoint']}")
    return 0
