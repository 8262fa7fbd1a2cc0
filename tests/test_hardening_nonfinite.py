"""Issue #17.2 / #12.7: broken models never look perfect; metrics.json is strict JSON."""

from __future__ import annotations

import json
import math
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import TINY
from safetensors.torch import load_file, save_file
from test_reliability import synthetic_dataset

from focalad_rl.checkpoint import WEIGHTS, CheckpointError, save_checkpoint
from focalad_rl.cli import main
from focalad_rl.evaluation.policies import FocalADPolicy
from focalad_rl.metrics.boxes import boxes_intersect
from focalad_rl.metrics.motion import motion_errors, motion_sums
from focalad_rl.metrics.planning import planning_metrics
from focalad_rl.model import FocalAD
from focalad_rl.runs import RunDir

NAN = float("nan")


def _strict_loads(text: str):
    def refuse(name):
        raise ValueError(f"non-standard JSON constant {name}")
    return json.loads(text, parse_constant=refuse)


# --- metrics: NaN is never a pass ----------------------------------------------------------------------------

def test_a_nan_box_intersects_everything():
    far = [100.0, 100.0, 0.0, 4.0, 2.0]
    assert not boxes_intersect([0.0, 0.0, 0.0, 4.0, 2.0], far)  # a clean gap separates
    for bad in ([NAN, 0.0, 0.0, 4.0, 2.0], [0.0, 0.0, NAN, 4.0, 2.0], [0.0, 0.0, 0.0, math.inf, 2.0]):
        assert boxes_intersect(bad, far), bad


def _straight(batch: int) -> np.ndarray:
    """[B, 6, 2] ego path at 10 m/s straight ahead (m)."""
    t = 0.5 * np.arange(1, 7)
    return np.broadcast_to(np.stack([10 * t, 0 * t], axis=-1), (batch, 6, 2)).copy()


def test_a_nan_plan_is_a_collision_and_its_l2_stays_nan():
    gt = _straight(2)
    agents = np.zeros((2, 1, 12, 5))
    agents[..., :] = [0.0, 20.0, 0.0, 4.0, 2.0]  # one car 20 m to the left: nobody collides
    valid = np.ones((2, 1, 12), bool)
    plan = gt.copy()
    plan[1] = NAN  # sample 1: a broken model
    m = planning_metrics(plan, gt, np.ones((2, 6), bool), agents, valid, convention="uniad")
    assert m["collision_1s"] == pytest.approx(0.5) and m["collision_3s"] == pytest.approx(0.5)
    assert math.isnan(m["l2_1s"]) and math.isnan(m["l2_avg"])
    late = gt.copy()
    late[:, 5] = np.inf  # only the last step overflows
    stp3 = planning_metrics(late, gt, np.ones((2, 6), bool), agents, valid, convention="stp3")
    assert stp3["l2_1s"] == pytest.approx(0.0) and not math.isfinite(stp3["l2_3s"])  # not averaged away
    assert stp3["collision_3s"] == pytest.approx(1 / 6)  # step 6 of 6 collides for both samples


def test_nan_motion_predictions_are_misses_not_hits():
    gt = np.zeros((3, 12, 2))
    gt[..., 0] = np.arange(12)
    pred = np.broadcast_to(gt[:, None], (3, 6, 12, 2)).copy()
    pred[1:] = NAN
    errors = motion_errors(pred, gt, np.ones((3, 12), bool))
    assert errors["miss"].tolist() == [False, True, True]
    sums = motion_sums(gt[:, 0][None], np.ones((1, 3)), np.ones((1, 3), bool), pred[None], gt[:, 0][None],
                       np.ones((1, 3), bool), gt[None], np.ones((1, 3, 12), bool))
    metrics = sums.metrics()
    assert metrics["miss_rate"] == pytest.approx(2 / 3)
    assert metrics["epa"] == pytest.approx(1 / 3)  # one trajectory true positive of three
    assert math.isnan(metrics["min_ade"])


def test_metrics_json_is_strict_json(tmp_path):
    run = RunDir(tmp_path)
    run.write_metrics({"a": NAN, "b": [math.inf, 1.0], "c": np.float32("nan"), "d": np.array([1.0, -np.inf]),
                       "e": {"f": np.float64(2.5)}})
    data = _strict_loads(run.metrics_path.read_text())
    assert data == {"a": None, "b": [None, 1.0], "c": None, "d": [1.0, None], "e": {"f": 2.5}}


# --- checkpoints with NaN weights or non-finite outputs: one line naming them ---------------------------------

@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return synthetic_dataset(tmp_path_factory.mktemp("nonfinite") / "data", n_train=4, n_val=6)


def _tiny(path: Path) -> Path:
    torch.manual_seed(0)
    return save_checkpoint(path, FocalAD(TINY).eval())


@pytest.fixture(scope="module")
def overflowing(tmp_path_factory):
    """Finite weights whose plan outputs overflow to inf (what a diverged run can leave)."""
    path = _tiny(tmp_path_factory.mktemp("ckpt") / "overflow")
    tensors = load_file(str(path / WEIGHTS))
    for key in tensors:
        if key.startswith("planner.plan_head."):
            tensors[key] = tensors[key] * 1e25
    save_file(tensors, str(path / WEIGHTS))
    return path


@pytest.fixture(scope="module")
def nan_weights(tmp_path_factory):
    path = _tiny(tmp_path_factory.mktemp("ckpt") / "nan")
    tensors = load_file(str(path / WEIGHTS))
    key = min(tensors)
    tensors[key] = torch.full_like(tensors[key], NAN)
    save_file(tensors, str(path / WEIGHTS))
    return path


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


def test_open_loop_refuses_a_checkpoint_with_nonfinite_outputs(overflowing, dataset, tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["evaluate", "--checkpoint", str(overflowing), "--data", str(dataset), "--open-loop",
                 "nominal-val", "--set", "device=cpu", "--out", str(out)])
    err = _one_line_error(capsys)
    assert code == 2 and str(overflowing) in err and "not finite" in err and "plan_traj" in err
    assert not (out / "metrics.json").exists()  # never scored


def test_nan_weights_are_refused_at_load_naming_the_file(nan_weights, dataset, tmp_path, capsys):
    code = main(["evaluate", "--checkpoint", str(nan_weights), "--data", str(dataset), "--open-loop",
                 "nominal-val", "--set", "device=cpu", "--out", str(tmp_path / "run")])
    err = _one_line_error(capsys)
    assert code == 2 and str(nan_weights / WEIGHTS) in err and "NaN/inf" in err


def test_closed_loop_refuses_nonfinite_plans_naming_the_checkpoint(overflowing, tmp_path, capsys):
    policy = FocalADPolicy(overflowing)
    import gymnasium as gym

    import focalad_rl.envs  # noqa: F401

    obs, _ = gym.make("focalad/nominal-v0", config={"duration": 2.0}).reset(seed=0)
    with pytest.raises(CheckpointError, match=f"{overflowing}.*not finite"):
        policy.act(obs)
    code = main(["evaluate", "--checkpoint", str(overflowing), "--closed-loop", "cut-in", "--episodes", "1",
                 "--set", "device=cpu", "--set", "closed_loop.duration=2.0", "--out", str(tmp_path / "run")])
    err = _one_line_error(capsys)
    assert code == 2 and str(overflowing) in err and "closed loop" in err
    assert not (tmp_path / "run" / "metrics.json").exists()


def test_the_error_survives_the_worker_pool():
    """Closed loop with workers > 1 re-raises a worker's exception in the parent by pickling it."""
    err = CheckpointError("runs/x: model output 'plan_traj' is not finite")
    again = pickle.loads(pickle.dumps(err))  # our own object, made on the line above
    assert type(again) is CheckpointError and str(again) == str(err)
