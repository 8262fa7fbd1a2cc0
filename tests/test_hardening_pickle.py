"""Issue #17.1: SB3 baselines load without unpickling; a crafted .zip never runs its payload."""

from __future__ import annotations

import base64
import json
import pickle
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import Payload

from focalad_rl.algos.sb3_baseline import (
    MODEL_FILE,
    SB3BaselineConfig,
    normalised_to_waypoints,
    train_sb3_baseline,
)
from focalad_rl.cli import main
from focalad_rl.evaluation.policies import SB3Policy, policy_from_spec

ROOT = Path(__file__).resolve().parents[1]
TINY = {"total_steps": 64, "n_envs": 2, "n_steps": 32, "batch_size": 32, "n_epochs": 1, "duration": 4.0,
        "evaluate": False}


def crafted_zip(path: Path, marker: Path) -> Path:
    """An SB3 .zip whose ``lr_schedule`` is a pickle that writes ``marker`` when ``PPO.load`` reads it."""
    blob = base64.b64encode(pickle.dumps(Payload(marker))).decode()
    data = {"lr_schedule": {":type:": "<class 'function'>", ":serialized:": blob}}
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("data", json.dumps(data))
    return path


def test_crafted_payload_is_real(tmp_path):
    """The control: with --trust-pickle the payload does run (so the refusal below is what protects)."""
    marker = tmp_path / "pwned"
    evil = crafted_zip(tmp_path / "evil.zip", marker)
    with pytest.raises(Exception):  # noqa: B017  (the fake zip has no policy; the payload ran before that)
        SB3Policy(evil, variant="discrete", trust_pickle=True).model  # noqa: B018
    assert marker.exists()


def test_evaluate_refuses_a_pickled_zip_and_never_runs_it(tmp_path, capsys):
    marker = tmp_path / "pwned"
    evil = crafted_zip(tmp_path / "evil.zip", marker)
    with pytest.raises(ValueError, match="--trust-pickle"):
        policy_from_spec(str(evil))
    with pytest.raises(ValueError, match="--trust-pickle"):
        policy_from_spec(f"evil={evil}")
    code = main(["evaluate", "--checkpoint", str(ROOT / "pretrained" / "focalad-highway"), "--closed-loop",
                 "cut-in", "--episodes", "1", "--baselines", f"evil={evil}", "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and "evil.zip" in err and "unpickl" in err and "--trust-pickle" in err
    assert not marker.exists()


def test_a_zip_beside_a_mismatching_export_is_refused(tmp_path):
    """A legitimate export next to a swapped .zip does not vouch for it."""
    run = tmp_path / "run"
    train_sb3_baseline(SB3BaselineConfig(variant="discrete", **TINY), run)
    marker = tmp_path / "pwned"
    crafted_zip(run / MODEL_FILE, marker)  # replaced after training
    with pytest.raises(ValueError, match="sha256"):
        SB3Policy(run / MODEL_FILE)
    assert SB3Policy(run).variant == "discrete"  # the run directory itself still loads from the safe files
    assert not marker.exists()


@pytest.mark.parametrize("variant", ["trajectory", "discrete"])
def test_safe_export_acts_exactly_like_the_pickled_model(tmp_path, variant):
    """The safetensors + JSON rebuild gives the same deterministic actions as ``PPO.load``."""
    from focalad_rl.envs.wrappers import FLAT_SIZE

    run = tmp_path / variant
    train_sb3_baseline(SB3BaselineConfig(variant=variant, **TINY), run)
    spec = json.loads((run / SB3Policy.SPEC_FILE).read_text())
    assert spec["variant"] == variant and spec["observation_space"]["shape"] == [FLAT_SIZE]
    assert spec["net_arch"] == {"pi": [64, 64], "vf": [64, 64]} and spec["activation"] == "Tanh"
    safe = policy_from_spec(str(run / MODEL_FILE))  # the zip is vouched for by the export's sha256
    assert isinstance(safe, SB3Policy) and not safe.pickled and safe.variant == variant
    from stable_baselines3 import PPO

    pickled = PPO.load(run / MODEL_FILE)  # our own file, made just above: the reference behaviour
    rng = np.random.default_rng(0)
    from focalad_rl import scene as S

    for _ in range(5):
        obs = {k: rng.normal(size=S.SCENE_FIELDS[k].shape).astype(np.float32) for k in S.OBSERVATION_KEYS}
        from focalad_rl.envs.wrappers import flatten_scene

        reference, _ = pickled.predict(flatten_scene(obs), deterministic=True)
        expected = int(reference) if variant == "discrete" else normalised_to_waypoints(reference)
        np.testing.assert_array_equal(np.asarray(safe.act(obs)), np.asarray(expected))


def test_a_damaged_export_gives_one_line_naming_the_file(tmp_path):
    run = tmp_path / "run"
    train_sb3_baseline(SB3BaselineConfig(variant="discrete", **TINY), run)
    spec_path = run / SB3Policy.SPEC_FILE
    spec = json.loads(spec_path.read_text())
    spec_path.write_text(json.dumps({**spec, "activation": "os.system"}))
    with pytest.raises(ValueError, match=re.escape(str(spec_path)) + ".*activation") as err:
        SB3Policy(run).model  # noqa: B018
    assert "\n" not in str(err.value)
    spec_path.write_text(json.dumps({**spec, "net_arch": {"pi": [32, 64], "vf": [64, 64]}}))
    with pytest.raises(ValueError, match="sb3_policy.safetensors.*shape") as err:
        SB3Policy(run).model  # noqa: B018
    assert "\n" not in str(err.value)


def test_nothing_in_the_repo_unpickles():
    """A grep of our sources: no torch.load without weights_only=True, no pickle.load, no allow_pickle=True,
    and PPO.load only in SB3Policy's --trust-pickle branch (checked to be that branch below)."""
    sources = [p for d in ("focalad_rl", "algos", "envs", "benchmarks", "scripts", "experiments")
               for p in (ROOT / d).rglob("*.py")]
    offenders = []
    for path in sources:
        for number, line in enumerate(path.read_text().splitlines(), start=1):
            code = line.split("#", 1)[0]
            bad = (("torch.load(" in code and "weights_only=True" not in code)
                   or re.search(r"\b(c?pickle|cloudpickle|dill|joblib)\.loads?\(", code)
                   or "allow_pickle=True" in code
                   or ("PPO.load(" in code and path.name != "policies.py"))
            if bad:
                offenders.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()}")
    assert offenders == []
    policies = (ROOT / "focalad_rl" / "evaluation" / "policies.py").read_text()
    assert policies.count("PPO.load(") == 1
    branch = policies[policies.index("if self.pickled:\n                # only with trust_pickle"):]
    assert branch.index("PPO.load(") < branch.index("else:")
