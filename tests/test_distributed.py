"""``torchrun --nproc-per-node 2 -m focalad_rl pretrain`` (gloo, 2 CPU processes) against one process.

Equivalence as measured here (45 random scenes, global batch 8 and a last batch of 5, 12 AdamW steps at lr
1e-3, dropout 0): final train loss relative difference 7e-8 and validation metrics 1.2e-7, both asserted
below 1e-5 relative; weights: 99 % of the entries within 3e-8 (asserted 1e-6), the largest difference 1.0e-3.
The large ones are the ~0.2 % of entries whose exact gradient is zero (the shared bias of the mode logits,
attention key biases: a softmax ignores both), where Adam's g / sqrt(v) turns float-rounding noise into
steps of about the learning rate without changing any output; they are asserted only below lr x steps. Without
the all-reduced loss normalisation (``imitation_loss(count_mean=...)``) the same pair differs by 1.7e-3 in the
loss, 4e-3 in the metrics and 4e-4 at the weights' 99th percentile.
"""

import json
import os
import socket
import subprocess
import sys
from dataclasses import replace

import pytest
import torch
from conftest import TINY
from safetensors.torch import load_file
from test_model import make_scene  # tests/ is on sys.path under pytest's default import mode
from test_reliability import synthetic_dataset

from focalad_rl.cli import main
from focalad_rl.losses.imitation import LOSS_KEYS, imitation_loss
from focalad_rl.model import FocalAD

RUN = ["--set", "model.hidden_dim=16", "--set", "model.heads=2", "--set", "model.encoder_layers=1",
       "--set", "optim.epochs=2", "--set", "optim.batch_size=8", "--set", "optim.lr=1e-3",
       "--set", "optim.warmup_steps=2", "--set", "threads=1", "--set", "device=cpu",
       "--set", "progress=false"]
LOSS_RTOL = 1e-5
WEIGHT_Q99_ATOL = 1e-6
WEIGHT_MAX_ATOL = 1e-3 * 12  # lr x steps: what Adam can move an entry whose gradient is rounding noise


# run under torchrun in place of `-m focalad_rl`: rank 1 alone asks to stop at its 3rd look at the stop flag
STOP_ON_RANK_1 = """
import os, sys
from focalad_rl.algos import pretrain
from focalad_rl.cli import main

class StopOnRank1(pretrain.GracefulStop):
    looks = 0

    @property
    def requested(self):
        StopOnRank1.looks += 1
        if os.environ["RANK"] == "1" and StopOnRank1.looks == 3:
            self.request()
        return self.signum is not None

pretrain.GracefulStop = StopOnRank1
sys.exit(main(sys.argv[1:]))
"""


def torchrun(*argv: str, cwd, entry: tuple[str, ...] = ("-m", "focalad_rl")) -> subprocess.CompletedProcess:
    with socket.socket() as s:  # a free port for the rendezvous; a parallel test session may run its own
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}
    return subprocess.run([sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2",
                           "--master-addr", "127.0.0.1", "--master-port", str(port), *entry, *argv],
                          capture_output=True, text=True, env=env, cwd=cwd, timeout=180, check=False)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    # 45 samples: 5 global batches of 8 and a last one of 5 (3 + 2 per rank: uneven shards)
    return synthetic_dataset(tmp_path_factory.mktemp("ddp") / "data", n_train=45, n_val=8)


@torch.no_grad()  # values suffice: the gradient of a sum of rescaled terms follows them
def test_rescaled_shard_losses_average_to_the_global_batch_loss():
    """In-process, no torchrun: the two halves of a batch with uneven valid entries, each rescaled by its
    count over the mean count, average to the whole batch's terms (their gradients then do too)."""
    torch.manual_seed(0)
    model = FocalAD(replace(TINY, dropout=0.0)).eval()
    scene = make_scene(6)
    scene["agents_valid"][:2, 3:] = False  # the first shard sees fewer agents than the second
    scene["ego_future_valid"][1, :] = False
    whole = imitation_loss(model(scene), scene)
    shards = [scene[:2], scene[2:]]
    outputs = [model(part) for part in shards]
    counts = []

    def record(local):  # pass 1: collect both shards' counts; pass 2: their mean, as all_reduce would give
        counts.append(local)
        return local

    for out, part in zip(outputs, shards):
        imitation_loss(out, part, count_mean=record)
    mean = (counts[0] + counts[1]) / 2
    halves = [imitation_loss(out, part, count_mean=lambda _: mean) for out, part in zip(outputs, shards)]
    plain = [imitation_loss(out, part) for out, part in zip(outputs, shards)]
    for key in set(LOSS_KEYS) - {"agents_supervised"}:
        assert (halves[0][key] + halves[1][key]) / 2 == pytest.approx(float(whole[key]), rel=1e-6), key
    assert (plain[0]["motion"] + plain[1]["motion"]) / 2 != pytest.approx(float(whole["motion"]), rel=1e-3), \
        "the uneven shards must make a plain mean of per-shard means differ"


def weights(run) -> dict[str, torch.Tensor]:
    return load_file(str(run / "checkpoints" / "last" / "model.safetensors"))


def test_two_processes_match_one_on_the_same_global_batches(dataset, tmp_path):
    one = tmp_path / "one"
    assert main(["pretrain", "--out", str(one), "--set", f"data={dataset}", *RUN,
                 "--set", "model.dropout=0"]) == 0
    # no --out: rank 0 names the run directory, rank 1 must write into the same one
    res = torchrun("pretrain", "--set", f"data={dataset}", *RUN, "--set", "model.dropout=0", cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    runs = list((tmp_path / "runs" / "pretrain").iterdir())
    assert len(runs) == 1, runs
    two = runs[0]
    assert res.stdout.count("pretrain: done") == 1, "only rank 0 reports"

    a, b = json.loads((one / "metrics.json").read_text()), json.loads((two / "metrics.json").read_text())
    assert (a["processes"], b["processes"]) == (1, 2) and a["steps"] == b["steps"] == 12
    assert b["train_loss"] == pytest.approx(a["train_loss"], rel=LOSS_RTOL)
    for split, metrics in a["val"].items():
        for key, value in metrics.items():
            assert b["val"][split][key] == pytest.approx(value, rel=LOSS_RTOL, abs=1e-7), (split, key)
    wa, wb = weights(one), weights(two)
    assert wa.keys() == wb.keys()
    diff = torch.cat([(wa[k] - wb[k]).abs().flatten() for k in wa]).double()
    assert torch.quantile(diff, 0.99) < WEIGHT_Q99_ATOL and diff.max() < WEIGHT_MAX_ATOL
    assert [p.name for p in (two / "checkpoints").iterdir()] == ["last"]


def test_a_stop_on_one_rank_stops_all_and_resume_is_bit_identical(dataset, tmp_path):
    """Rank 1 alone is asked to stop mid-epoch; every rank stops at the same batch, rank 0 checkpoints and
    prints a torchrun resume command; the resumed run ends bit-identical to an uninterrupted one, dropout on
    (so every rank's own dropout stream must come back from the checkpoint)."""
    full, part = tmp_path / "full", tmp_path / "part"
    args = ["pretrain", "--set", f"data={dataset}", *RUN, "--set", "model.dropout=0.1"]
    assert torchrun(*args, "--out", str(full), cwd=tmp_path).returncode == 0
    script = tmp_path / "stop_on_rank_1.py"
    script.write_text(STOP_ON_RANK_1)
    res = torchrun(*args, "--out", str(part), cwd=tmp_path, entry=(str(script),))
    assert res.returncode != 0, res.stderr[-3000:]
    assert "stopped by SIGTERM at epoch 1 batch 3 (step 3)" in res.stderr, res.stderr[-3000:]
    assert "Resume with: torchrun --nproc-per-node 2 -m focalad_rl pretrain" in res.stderr
    res = torchrun(*args, "--out", str(part), "--resume", cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "resuming epoch 1 batch 3" in res.stdout
    wf, wp = weights(full), weights(part)
    assert all(torch.equal(wf[k], wp[k]) for k in wf), "resumed run is bit-identical to the uninterrupted one"
    assert json.loads((part / "metrics.json").read_text())["history"] == \
        json.loads((full / "metrics.json").read_text())["history"]


def test_a_global_batch_that_does_not_split_is_one_error(monkeypatch):
    """Checked in-process (no torchrun): pretrain calls this before it reads any data."""
    from focalad_rl import distributed
    from focalad_rl.config import ConfigError

    monkeypatch.setattr(distributed, "world_size", lambda: 2)
    assert distributed.local_batch_size(8) == 4
    with pytest.raises(ConfigError, match=r"^optim.batch_size=7 does not divide over 2 processes; use a "
                                          r"multiple of 2$"):
        distributed.local_batch_size(7)
