"""Fault injection (docs/reliability.md): SIGKILL and resume, SIGTERM/SIGINT stops, a dying env worker, NaNs,
and hostile or damaged checkpoints, datasets and configs."""

import json
import os
import pickle
import shlex
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import torch
from conftest import TINY, Payload
from safetensors.torch import load_file

from focalad_rl import scene as S
from focalad_rl.algos.finetune_env import FinetuneEnvFactory
from focalad_rl.algos.pretrain import PretrainConfig
from focalad_rl.checkpoint import CheckpointError, load_checkpoint, load_training_state, save_checkpoint
from focalad_rl.cli import main
from focalad_rl.config import ConfigError, load_config
from focalad_rl.data.dataset import open_split
from focalad_rl.data.shards import DatasetError, write_manifest, write_shard
from focalad_rl.model import FocalAD

TINY_ARGS = ["--set", "model.hidden_dim=16", "--set", "model.heads=2", "--set", "model.encoder_layers=1"]
# 2 epochs x 24 steps of 2 samples, a checkpoint after every step: long enough to be killed mid-epoch
PRETRAIN = [*TINY_ARGS, "--set", "optim.epochs=2", "--set", "optim.batch_size=2", "--set", "optim.warmup_steps=4",
            "--set", "threads=1", "--set", "device=cpu", "--set", "progress=false",
            "--set", "checkpoint_every_steps=1"]
FINETUNE = ["--set", "duration=3.0", "--set", "ppo.frames_per_batch=16", "--set", "ppo.minibatch_size=8",
            "--set", "ppo.num_envs=2", "--set", "ppo.eval_episodes=1", "--set", "checkpoint_every=1",
            "--set", "progress=false", "--set", "threads=1", "--set", "device=cpu"]


def synthetic_dataset(root: Path, n_train: int = 48, n_val: int = 8, seed: int = 0) -> Path:
    """A contract-valid dataset of random scenes (no simulator: seconds instead of a collection)."""
    g = torch.Generator().manual_seed(seed)
    splits = {}
    for split, n in (("nominal-train", n_train), ("nominal-val", n_val), ("adversarial-val", n_val)):
        td = S.empty_scene((n,), with_data=True)
        for key, f in S.SCENE_FIELDS.items():
            shape = td[key].shape
            td[key] = torch.rand(shape, generator=g) > 0.2 if f.kind == "bool" else torch.randn(shape, generator=g)
        td["critical"] = torch.rand(td["critical"].shape, generator=g)
        td["ego_future_valid"][:] = True
        td["meta", "episode"] = torch.arange(n) // 4
        splits[split] = {"num_samples": n, "num_episodes": n // 4, "shards": [write_shard(root, split, 0, td)]}
    write_manifest(root, config={}, env_config={}, criticality={}, splits=splits)
    return root


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return synthetic_dataset(tmp_path_factory.mktemp("reliability") / "data")


@pytest.fixture(scope="module")
def reference(dataset, tmp_path_factory):
    """The uninterrupted run every interrupted one must reproduce."""
    run = tmp_path_factory.mktemp("reference") / "run"
    assert main(["pretrain", "--out", str(run), "--set", f"data={dataset}", *PRETRAIN]) == 0
    return json.loads((run / "metrics.json").read_text()), load_file(str(run / "checkpoints/last/model.safetensors"))


def assert_same_run(run: Path, reference) -> None:
    """Bit-identical final metrics (every epoch's validation numbers) and final weights."""
    metrics, weights = reference
    got = json.loads((run / "metrics.json").read_text())
    assert got["steps"] == metrics["steps"]
    assert [h["val"] for h in got["history"]] == [h["val"] for h in metrics["history"]]
    resumed = load_file(str(run / "checkpoints/last/model.safetensors"))
    assert resumed.keys() == weights.keys()
    assert all(torch.equal(resumed[k], weights[k]) for k in weights)


def start_cli(*argv: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "OMP_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, "-m", "focalad_rl", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


def wait_for_checkpoint(run: Path, proc: subprocess.Popen, key: str, minimum: int, timeout: float = 90) -> int:
    """Poll ``checkpoints/last/config.json`` until its meta[key] >= minimum; return the value seen."""
    deadline = time.monotonic() + timeout
    path = run / "checkpoints" / "last" / "config.json"
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"run ended early (rc {proc.returncode}): {proc.stderr.read()[-2000:]}")
        try:
            value = int(json.loads(path.read_text())["meta"][key])
        except (OSError, ValueError, KeyError):  # not written yet, or caught between two renames
            value = -1
        if value >= minimum:
            return value
        time.sleep(0.02)
    proc.kill()
    pytest.fail(f"no checkpoint with {key} >= {minimum} within {timeout} s")


# ---------------------------------------------------------------- crash safety and graceful stop (pretraining)


def test_sigkill_mid_epoch_then_resume_is_bit_identical(dataset, reference, tmp_path):
    run = tmp_path / "run"
    args = ["pretrain", "--out", str(run), "--set", f"data={dataset}", *PRETRAIN]
    proc = start_cli(*args)
    wait_for_checkpoint(run, proc, "step", 3)
    proc.send_signal(signal.SIGKILL)  # no handler, no flush: whatever is on disk is all there is
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    assert not (run / "metrics.json").exists()
    survivor = run / "checkpoints" / "last"
    survivor = survivor if survivor.exists() else survivor.with_name("last.prev")  # killed mid-swap
    state = load_training_state(survivor)
    assert state["epoch"] == 0 and 0 < state["batch"] < 24, "the kill landed mid-epoch"

    assert main([*args, "--resume"]) == 0
    assert_same_run(run, reference)


def test_sigterm_writes_checkpoint_and_prints_resume_command(dataset, reference, tmp_path):
    run = tmp_path / "run"
    proc = start_cli("pretrain", "--out", str(run), "--set", f"data={dataset}", *PRETRAIN)
    wait_for_checkpoint(run, proc, "step", 3)
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM, stderr
    line = [ln for ln in stderr.splitlines() if "stopped by SIGTERM" in ln]
    assert len(line) == 1 and "Resume with: focalad-rl pretrain --config" in line[0], stderr
    assert line[0].endswith("--resume")
    last = run / "checkpoints" / "last"
    model, info, _ = load_checkpoint(last)
    state = load_training_state(last)
    assert isinstance(model, FocalAD) and state["step"] == info["meta"]["step"] >= 3

    # a kill between the two renames of the next save leaves only last.prev: resume must take it
    swapped = tmp_path / "swapped"
    shutil.copytree(run, swapped)
    (swapped / "checkpoints" / "last").rename(swapped / "checkpoints" / "last.prev")
    (swapped / "checkpoints" / ".last.tmp999999").mkdir()  # the half-written new one
    assert main(["pretrain", "--out", str(swapped), "--set", f"data={dataset}", *PRETRAIN, "--resume"]) == 0
    assert_same_run(swapped, reference)

    words = shlex.split(line[0].split("Resume with: ", 1)[1])
    assert words[:2] == ["focalad-rl", "pretrain"]
    assert main(words[1:]) == 0  # the printed command, verbatim
    assert_same_run(run, reference)


def test_finetune_sigint_checkpoints_and_resumes(tmp_path):
    torch.manual_seed(0)
    init = save_checkpoint(tmp_path / "init", FocalAD(TINY))
    run = tmp_path / "ft"
    proc = start_cli("finetune", "--init", str(init), "--out", str(run), *FINETUNE,
                     "--set", "ppo.critic_warmup_iters=1", "--set", "ppo.total_frames=1600")
    wait_for_checkpoint(run, proc, "iteration", 1)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=90)
    assert proc.returncode == 128 + signal.SIGINT, stderr
    line = [ln for ln in stderr.splitlines() if "stopped by SIGINT" in ln]
    assert len(line) == 1 and f"--init {init}" in line[0] and line[0].endswith("--resume"), stderr
    state = load_training_state(run / "checkpoints" / "last")
    frames = state["frames"]
    assert frames == 16 * state["iteration"] and [h["frames"] for h in state["history"]][-1] == frames

    words = shlex.split(line[0].split("Resume with: ", 1)[1])
    assert main([*words[1:], "--set", f"ppo.total_frames={frames + 16}"]) == 0
    history = json.loads((run / "metrics.json").read_text())["history"]
    assert [h["frames"] for h in history] == list(range(16, frames + 17, 16))


# ---------------------------------------------------------------- a dying env worker


@pytest.fixture()
def tiny_policy():
    from focalad_rl.algos.actor import collection_policy, make_actor_critic

    return collection_policy(make_actor_critic(FocalAD(TINY)))


class DyingEnvFactory(FinetuneEnvFactory):
    """The fine-tuning env, except that its worker process exits abruptly after ``die_after`` steps."""

    die_after: int = 0

    def __call__(self):
        env = super().__call__()
        if self.die_after:
            base_step, count = env.base_env._step, [0]

            def step(tensordict):
                count[0] += 1
                if count[0] > self.die_after:
                    os._exit(3)  # no exception, no cleanup: what the OOM killer or a segfault looks like
                return base_step(tensordict)

            env.base_env._step = step
        return env


def test_dead_env_worker_raises_instead_of_hanging(tiny_policy):
    from torchrl.collectors import Collector
    from torchrl.envs import ParallelEnv

    policy = tiny_policy
    factories = [DyingEnvFactory("focalad/adversarial-v0", {"duration": 3.0}) for _ in range(2)]
    factories[1].die_after = 3
    outcome = {}

    def collect():
        env = ParallelEnv(2, factories, mp_start_method="spawn")
        try:
            collector = Collector(env, policy, frames_per_batch=8, total_frames=64,
                                  auto_register_policy_transforms=False)
            for _ in collector:
                pass
            outcome["result"] = "finished"
        except Exception as err:  # noqa: BLE001 - the error itself is what the test inspects
            outcome["result"] = err
        finally:
            try:
                env.close()
            except Exception:  # noqa: BLE001, S110 - the workers are already torn down
                pass

    thread = threading.Thread(target=collect, daemon=True)
    thread.start()
    thread.join(timeout=150)
    assert not thread.is_alive(), "collection hung after an env worker died"
    error = outcome["result"]
    # torchrl names the worker (and its exit code when it notices the exit before a missing reply)
    assert isinstance(error, RuntimeError) and "worker 1" in str(error), error
    assert "exit code 3" in str(error) or "dead" in str(error), error


# ---------------------------------------------------------------- numerical faults


def _faulty_loss(monkeypatch, module, schedule: dict[int, str]):
    """Make call n of ``module.imitation_loss`` return a NaN loss ("loss") or a finite loss with NaN
    gradients ("grad"); the others pass through."""
    real, calls = module.imitation_loss, [0]

    def loss(outputs, batch, config):
        calls[0] += 1
        out = dict(real(outputs, batch, config))
        fault = schedule.get(calls[0], schedule.get("after") if calls[0] > schedule.get("from", 1 << 30) else None)
        if fault == "loss":
            out["total"] = out["total"] * float("nan")
        elif fault == "grad":
            out["total"] = out["total"] + torch.sqrt(out["total"] * 0)  # value +0, gradient inf * 0 = NaN
        return out

    monkeypatch.setattr(module, "imitation_loss", loss)


def test_pretrain_skips_and_counts_nonfinite_steps(dataset, tmp_path, monkeypatch):
    from focalad_rl.algos import pretrain

    _faulty_loss(monkeypatch, pretrain, {3: "loss", 4: "grad", 6: "grad"})
    run = tmp_path / "run"
    assert main(["pretrain", "--out", str(run), "--set", f"data={dataset}", *PRETRAIN, "--set", "optim.epochs=1",
                 "--set", "checkpoint_every_steps=0", "--set", "max_train_samples=16"]) == 0
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["skipped"] == {"loss": 1, "grad": 2} and metrics["skipped_steps"] == 3
    assert metrics["steps"] == 8 - 3
    weights = load_file(str(run / "checkpoints/last/model.safetensors"))
    assert all(torch.isfinite(v).all() for v in weights.values())


def test_pretrain_aborts_after_bad_steps_in_a_row_keeping_last_checkpoint(dataset, tmp_path, monkeypatch,
                                                                           capsys):
    from focalad_rl.algos import pretrain

    _faulty_loss(monkeypatch, pretrain, {"from": 5, "after": "grad"})
    run = tmp_path / "run"
    code = main(["pretrain", "--out", str(run), "--set", f"data={dataset}", *PRETRAIN,
                 "--set", "checkpoint_every_steps=2", "--set", "optim.max_bad_steps=3"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1 and "3 non-finite losses/gradients in a row at step 5" in err[0]
    assert str(run / "checkpoints" / "last") in err[0]
    model, info, _ = load_checkpoint(run / "checkpoints" / "last")
    assert info["meta"]["step"] == 4 and all(torch.isfinite(p).all() for p in model.parameters())
    assert not (run / "metrics.json").exists()


def test_finetune_counts_and_aborts_on_nonfinite_steps(tmp_path, monkeypatch, capsys):
    from focalad_rl.algos.prior import RefinementPrior

    real, calls = RefinementPrior.kl, [0]

    def kl(self, policy, cached):
        calls[0] += 1  # 2 minibatches per batch: call 2 is batch 1's second; calls 5+ are batch 3
        value = real(self, policy, cached)
        if calls[0] == 2:
            return value + torch.sqrt(value * 0)  # finite value, gradient inf * 0 = NaN
        return value * float("nan") if calls[0] >= 5 else value

    monkeypatch.setattr(RefinementPrior, "kl", kl)
    torch.manual_seed(0)
    init = save_checkpoint(tmp_path / "init", FocalAD(TINY))
    run = tmp_path / "ft"
    code = main(["finetune", "--init", str(init), "--out", str(run), *FINETUNE, "--set", "ppo.epochs=1",
                 "--set", "ppo.critic_warmup_iters=0", "--set", "ppo.total_frames=64", "--set", "max_bad_steps=2"])
    err = capsys.readouterr().err.strip().splitlines()
    last = run / "checkpoints" / "last"
    assert code == 1 and err[-1] == (f"error: finetune: 2 non-finite losses/gradients in a row (skipped so far: "
                                     f"2 losses, 1 gradients); last good checkpoint: {last}"), err
    assert calls[0] == 6, "aborted at the second bad step of batch 3"
    state = load_training_state(last)
    assert state["iteration"] == 2 and state["skipped"] == {"loss": 0, "grad": 1}
    assert [h["skipped_steps"] for h in state["history"]] == [1.0, 1.0]  # cumulative
    assert [h["gradient_steps"] for h in state["history"]] == [1.0, 2.0]
    _, _, extra = load_checkpoint(last)
    assert all(torch.isfinite(v).all() for v in extra.values()), "a NaN reached the saved weights"
    assert not (run / "metrics.json").exists()


# ---------------------------------------------------------------- hostile inputs: never executed


@pytest.fixture()
def checkpoint(tmp_path):
    model = FocalAD(TINY)
    return save_checkpoint(tmp_path / "ckpt", model, training_state={"step": 1})


def _one_line_naming(err: Exception, path: Path) -> None:
    assert "\n" not in str(err) and str(path) in str(err), str(err)


def test_pickled_payloads_are_refused_and_never_run(checkpoint, dataset, tmp_path):
    marker = tmp_path / "PWNED"
    payload = pickle.dumps(Payload(marker))

    (checkpoint / "model.safetensors").write_bytes(payload)
    with pytest.raises(CheckpointError) as err:
        load_checkpoint(checkpoint)
    _one_line_naming(err.value, checkpoint / "model.safetensors")

    torch.save({"optimizer": Payload(marker)}, checkpoint / "training_state.pt")  # torch's own pickle format
    with pytest.raises(CheckpointError) as err:
        load_training_state(checkpoint)
    _one_line_naming(err.value, checkpoint / "training_state.pt")
    (checkpoint / "training_state.pt").write_bytes(payload)  # a bare (legacy) pickle
    with pytest.raises(CheckpointError):
        load_training_state(checkpoint)

    data = shutil.copytree(dataset, tmp_path / "data")
    shard = data / "nominal-train" / "shard-00000"
    (shard / "ego_status.memmap").write_bytes(payload)
    for verify in (True, False):  # the checksum, or without it the size check, stops it
        with pytest.raises(DatasetError) as err:
            open_split(data, "nominal-train", verify=verify)
        _one_line_naming(err.value, shard / "ego_status.memmap")
    (shard / "meta.json").write_bytes(payload)
    with pytest.raises(DatasetError) as err:
        open_split(data, "nominal-train", verify=False)
    _one_line_naming(err.value, shard / "meta.json")
    (data / "manifest.json").write_bytes(payload)
    with pytest.raises(DatasetError) as err:
        open_split(data, "nominal-train")
    _one_line_naming(err.value, data / "manifest.json")

    config = tmp_path / "evil.yaml"
    config.write_text(f"seed: !!python/object/apply:builtins.open [{str(marker)!r}, w]\n")
    with pytest.raises(ConfigError) as err:
        load_config(PretrainConfig, config)
    _one_line_naming(err.value, config)
    assert not marker.exists(), "a payload ran"


def test_damaged_files_give_one_line_errors_naming_the_file(checkpoint, dataset, tmp_path, capsys):
    weights = checkpoint / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[: weights.stat().st_size // 2])
    with pytest.raises(CheckpointError) as err:
        load_checkpoint(checkpoint)
    _one_line_naming(err.value, weights)

    state = checkpoint / "training_state.pt"
    state.write_bytes(state.read_bytes()[:100])
    with pytest.raises(CheckpointError) as err:
        load_training_state(checkpoint)
    _one_line_naming(err.value, state)

    (checkpoint / "config.json").write_text('{"format": 1, "kind": "foc')
    with pytest.raises(CheckpointError) as err:
        load_checkpoint(checkpoint)
    _one_line_naming(err.value, checkpoint / "config.json")

    data = shutil.copytree(dataset, tmp_path / "data")
    memmap = data / "nominal-val" / "shard-00000" / "agents.memmap"
    memmap.write_bytes(memmap.read_bytes()[:-8])
    with pytest.raises(DatasetError) as err:
        open_split(data, "nominal-val", verify=False)
    _one_line_naming(err.value, memmap)
    flipped = bytearray((data / "nominal-train" / "shard-00000" / "map.memmap").read_bytes())
    flipped[100] ^= 0xFF  # same size, one bad byte: only the checksum sees it
    (data / "nominal-train" / "shard-00000" / "map.memmap").write_bytes(bytes(flipped))
    with pytest.raises(DatasetError) as err:
        open_split(data, "nominal-train")
    _one_line_naming(err.value, data / "nominal-train" / "shard-00000" / "map.memmap")
    manifest = data / "manifest.json"
    manifest.write_text(manifest.read_text()[:200])
    with pytest.raises(DatasetError) as err:
        open_split(data, "nominal-train")
    _one_line_naming(err.value, manifest)

    assert main(["pretrain", "--out", str(tmp_path / "r"), "--set", "optim.lr=5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: --set: key 'optim.lr' = 5.0 is out of range [0.0, 1.0]"]
