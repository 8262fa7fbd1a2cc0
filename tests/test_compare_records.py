"""scripts/compare_records.py: which replayed episodes differ, beyond float32 noise, in outcome."""

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _script():
    spec = importlib.util.spec_from_file_location("compare_records", ROOT / "scripts" / "compare_records.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _record(seed: int, progress: float, collided: bool = False, wall_s: float = 0.2) -> dict:
    return {"scenario": "cut-in", "seed": seed, "collided": collided, "off_road": False, "completed": not collided,
            "progress_m": progress, "extra": {"steps": 30, "wall_s": wall_s}}


def test_float_noise_wall_time_and_outcomes_are_told_apart(tmp_path, capsys, monkeypatch):
    script = _script()
    assert script.same(_record(0, 279.7925232322), _record(0, 279.7925232322, wall_s=9.0), 0.0)  # wall time only
    noisy = _record(0, 279.7925232322 * (1 + 1e-8))
    assert not script.same(_record(0, 279.7925232322), noisy, 0.0)
    assert script.same(_record(0, 279.7925232322), noisy, script.RELATIVE)
    assert not script.same(_record(0, 279.79), _record(0, 279.79 * (1 + 1e-4)), script.RELATIVE)

    old = [_record(0, 100.0), _record(1, 200.0), _record(2, 300.0)]
    new = [_record(0, 100.0 * (1 + 1e-8)), _record(2, 150.0, collided=True)]  # a subset, in another order
    for name, records in (("old", old), ("new", new)):
        (tmp_path / f"{name}.json").write_text(json.dumps({"policies": {"p": {"records": records}}}))
    monkeypatch.setattr("sys.argv", ["compare_records.py", str(tmp_path / "old.json"), str(tmp_path / "new.json"),
                                     "p:p"])
    script.main()
    assert capsys.readouterr().out.strip() == (
        "p:p: 2 episodes (of 3), 2 records differ (1 by more than 1e-06 relative), 1 outcomes differ")
