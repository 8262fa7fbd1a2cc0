"""Print the old → new adversary ranges and where the old difficulty scale lands on the new one (markdown).

    .venv/bin/python experiments/adversary_ranges/difficulty_map.py > experiments/adversary_ranges/difficulty_map.md

For every parameter: the range before issue 14 (``PARAMS_BEFORE_14``) and now (``PARAMS``), both written
mild → severe, and for old difficulty 0.5 and 1.0 the new difficulty whose *centre* value is the same
(an episode draws ``t = clip(d + (u - 0.5) / 2, 0, 1)``, centre ``t = d``). A parameter whose range did not change
maps d → d.
"""

from __future__ import annotations

from focalad_rl.envs.adversaries import PARAMS, PARAMS_BEFORE_14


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
