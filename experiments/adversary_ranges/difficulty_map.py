"""Print the old → new adversary ranges and where the old difficulty scale lands on the new one (markdown).

    .venv/bin/python experiments/adversary_ranges/difficulty_map.py > experiments/adversary_ranges/difficulty_map.md

For every parameter: the range before issue 14 (``PARAMS_BEFORE_14``) and now (``PARAMS``), both written
mild → severe, and for old difficulty 0.5 and 1.0 the new difficulty whose *centre* value is the same
(an episode draws ``t = clip(d + (u - 0.5) / 2, 0, 1)``, centre ``t = d``). A parameter whose range did not change
maps d → d.
"""

from __future__ import annotations

from focalad_rl.envs.adversaries import PARAMS

#: the ranges before they were widened (mild, severe), kept here: only this table reads them
PARAMS_BEFORE_14: dict[str, dict[str, tuple[float, float]]] = {
    "cut-in": {"time_gap": (1.2, 0.4), "trigger_time": (3.0, 1.0), "lateral_time": (3.0, 1.2),
               "brake_decel": (2.0, 6.0), "brake_duration": (1.0, 3.0)},
    "sudden-brake": {"headway": (2.2, 1.0), "trigger_time": (5.0, 1.0), "brake_decel": (6.0, 9.0),
                     "final_speed": (12.0, 0.0)},
    "tailgate": {"headway": (0.8, 0.3), "max_brake": (6.0, 3.5), "trigger_time": (4.0, 1.0),
                 "slow_decel": (2.0, 4.0), "slow_speed": (18.0, 8.0)},
    "blind-spot": {"offset": (-8.0, -3.0), "block_distance": (90.0, 55.0), "block_speed": (10.0, 0.0),
                   "attack_accel": (2.0, 5.0)},
    "merge": {"merge_time": (5.0, 3.0), "time_gap": (1.2, 0.3), "speed_deficit": (2.0, 7.0),
              "lateral_time": (3.0, 1.5)},
}


def equivalent_difficulty(old: tuple[float, float], new: tuple[float, float], d: float) -> float:
    """The new difficulty whose centre value equals the old range's value at difficulty ``d``."""
    value = old[0] + d * (old[1] - old[0])
    return (value - new[0]) / (new[1] - new[0])


def main() -> None:
    print("| scenario | parameter | unit | before (mild → severe) | now (mild → severe) | old d=0.5 → new d | "
          "old d=1.0 → new d |")
    print("|---|---|---|---|---|---:|---:|")
    for scenario, specs in PARAMS.items():
        for name, spec in specs.items():
            new = (spec.mild, spec.severe)
            old = PARAMS_BEFORE_14[scenario].get(name)
            if old is None:
                print(f"| {scenario} | {name} | {spec.unit} | (new) | {new[0]:g} → {new[1]:g} | – | – |")
                continue
            half, full = (equivalent_difficulty(old, new, d) for d in (0.5, 1.0))
            print(f"| {scenario} | {name} | {spec.unit} | {old[0]:g} → {old[1]:g} | {new[0]:g} → {new[1]:g} | "
                  f"{half:.2f} | {full:.2f} |")


if __name__ == "__main__":
    main()
