"""focalad_rl.data: a tiny real collection end to end, futures against the log, determinism, and the reader's
one-line errors (corrupt shard, other format version, empty split, checksum mismatch, interrupted write)."""

import json
import shutil

import numpy as np
import pytest
import torch

from focalad_rl import scene as S
from focalad_rl.cli import main
from focalad_rl.config import ConfigError, load_config
from focalad_rl.data import DatasetError, load_manifest, load_split, minibatches, open_split
from focalad_rl.data.collect import collect, plan_jobs
from focalad_rl.data.config import CollectConfig, check_collect_config
from focalad_rl.data.rollout import EpisodeJob, run_expert_episode
from focalad_rl.data.samples import criticality, episode_samples, episode_tracks, future_boxes
from focalad_rl.data.shards import ShardWriter, remove_stale_temp, write_shard
from focalad_rl.envs.ground_truth import EpisodeLog, Snapshot

TINY = ["nominal_train.episodes=2", "nominal_val.episodes=2", "adversarial_val.episodes=2",
        "adversarial_val.scenarios=[cut-in, sudden-brake]", "episode_duration=8.0", "workers=1",
        "progress=false", "shard_size=5"]


def tiny_config(*extra: str) -> CollectConfig:
    return load_config(CollectConfig, None, [*TINY, *extra])


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("data") / "tiny"
    args = ["collect", "--out", str(root)] + [a for item in TINY for a in ("--set", item)]
    assert main(args) == 0
    return root


def copy_of(dataset, tmp_path):
    return shutil.copytree(dataset, tmp_path / "copy")


# --- end to end ---------------------------------------------------------------------------------------------
def test_tiny_collect_writes_shards_and_manifest_that_load_back_valid(dataset):
    manifest = load_manifest(dataset)
    assert manifest["format_version"] == 1 and set(manifest["splits"]) == {
        "nominal-train", "nominal-val", "adversarial-val"}
    steps = int((8.0 - 6.0) / 0.5) + 1  # t = 0 .. 2 s
    for name, split in manifest["splits"].items():
        assert len(split["episodes"]) == 2 and all("survived" in e for e in split["episodes"])
        td = load_split(dataset, name)
        S.validate_scene(td, require_data=True)
        assert td.batch_size[0] == split["num_samples"] == steps * split["num_episodes"]
        assert td["ego_future_valid"].all()  # every kept sample has its full 3 s plan target
        for shard in split["shards"]:
            assert (dataset / shard["path"]).is_dir() and shard["files"]
    seeds = {n: s["seeds"] for n, s in manifest["splits"].items()}
    assert seeds == {"nominal-train": [0, 1], "nominal-val": [100000, 100001], "adversarial-val": [200000, 200001]}
    adv = load_split(dataset, "adversarial-val")
    assert set(adv["meta", "scenario"].tolist()) <= {S.SCENARIOS.index("cut-in"), S.SCENARIOS.index("sudden-brake")}
    assert (adv["meta", "adversary"] >= 0).all()  # the adversary is in view in these scenarios
    assert (load_split(dataset, "nominal-train")["meta", "adversary"] == -1).all()
    assert json.loads((dataset / "metrics.json").read_text())["splits"]["nominal-train"]["rolled_out"] == 2


def test_shards_hold_whole_episodes_and_minibatches_cover_the_split(dataset):
    split = open_split(dataset, "nominal-train", verify=False)
    assert len(split.shards) == 2  # 5 samples per episode fill a shard of 5
    full = split.to_tensordict()
    seen = torch.cat([b["meta", "step"] * 1000 + b["meta", "seed"] for b in minibatches(split, 3, seed=4)])
    assert sorted(seen.tolist()) == sorted((full["meta", "step"] * 1000 + full["meta", "seed"]).tolist())
    a = [b["agents"] for b in minibatches(full, 4, seed=7)]
    b = [b["agents"] for b in minibatches(split, 4, seed=7)]
    assert all(torch.equal(x, y) for x, y in zip(a, b)) and len(a) == 3
    assert sum(1 for _ in minibatches(full, 4, seed=7, drop_last=True)) == 2


# --- futures against the log --------------------------------------------------------------------------------
def test_futures_match_the_logged_trajectories():
    job = EpisodeJob("t", 0, 3, "cut-in", 0.5, 8.0, steps=5)
    obs, ids, log, summary = run_expert_episode(job)
    assert summary["survived"]
    samples = episode_samples(obs, ids, log, steps=5, scenario=1, seed=3, episode=0)
    snaps = {round(s.time, 3): s for s in log.snapshots}
    for k in range(5):
        now = snaps[round(0.5 * k, 3)]
        ego_xy, ego_h = now.states[0, :2], now.states[0, 2]
        for j in range(1, 7):  # ego future step j = the logged ego j decisions later, in the ego frame at k
            later = snaps[round(0.5 * (k + j), 3)]
            xy, h = S.world_to_ego(later.states[0, :2], later.states[0, 2], ego_xy, ego_h)
            np.testing.assert_allclose(samples["ego_future"][k, j - 1], [*xy, h], atol=1e-4)
        agents, valid = samples["agents"][k], samples["agents_future_valid"][k]
        present = samples["agents_valid"][k, :, -1] & valid[:, 0]
        assert present.sum() >= 5
        # one step ahead ~ now + velocity * 0.5 s: along the road within 0.5 a t^2 for |a| <= 6 m/s^2; sideways
        # exact for lane keepers (a MOBIL lane change can start within the step, so only the median is tight)
        error = samples["agents_future"][k][present, 0, 0:2] - (agents[present, -1, 0:2]
                                                              + 0.5 * agents[present, -1, 4:6])
        assert np.abs(error[:, 0]).max() < 0.75 and np.median(np.abs(error[:, 1])) < 0.05
        sizes = agents[present][:, -1, 6:8]
        np.testing.assert_allclose(samples["agents_future"][k][present][:, 0, 3:5], sizes, atol=1e-5)
        assert not samples["agents_future_valid"][k][ids[k] < 0].any()
    assert samples["meta/adversary"][0] == np.flatnonzero(ids[0] == log.adversary_id)[0]


def _snap(time, rows, crashed=()):
    """A hand-made snapshot: rows = {id: (x, y, heading, speed)}; 5 m x 2 m cars."""
    ids = np.array(sorted(rows), dtype=np.int64)
    states = np.zeros((len(ids), 10))
    for r, i in enumerate(ids):
        x, y, h, v = rows[i]
        states[r, :8] = (x, y, h, v, 0.0, v, 5.0, 2.0)
    return Snapshot(time, ids, states, np.isin(ids, list(crashed)))


def test_crashes_and_absences_invalidate_futures_and_criticality_is_hand_checkable():
    # ego 0 at 20 m/s in lane y=0; car 1 same lane 30 m ahead, stopped, crashed at t=1.0 (valid then, not after);
    # car 2 leaves the log after t=0.5; car 3 sits centred in the next lane (y=+4, right of the ego in the world)
    snaps = []
    for f in range(8):
        t = 0.5 * f
        rows = {0: (20 * t, 0.0, 0.0, 20.0), 1: (30.0, 0.0, 0.0, 0.0), 3: (20 * t, 4.0, 0.0, 20.0)}
        if t <= 0.5:
            rows[2] = (20 * t - 40, 0.0, 0.0, 20.0)
        snaps.append(_snap(t, rows, crashed=(1,) if t >= 1.0 else ()))
    log = EpisodeLog("nominal", 0, -1, {}, snaps)
    tracks = episode_tracks(log)
    boxes, valid = future_boxes(tracks, np.array([1, 2, 3, -1]), 0, 12, np.zeros(2), 0.0)
    assert valid[0].tolist() == [True, True] + [False] * 10  # crash frame (t=1.0) kept, later frames dropped
    assert valid[1].tolist() == [True] + [False] * 11
    assert valid[2, :7].all() and not valid[2, 7:].any() and not valid[3].any()
    np.testing.assert_allclose(boxes[2, 0, :2], [10.0, -4.0])  # world y+ (right) is ego-frame y-
    now, now_valid = future_boxes(tracks, np.array([1, 3]), 0, 12, np.zeros(2), 0.0, include_current=True)
    ego, ego_valid = future_boxes(tracks, np.array([0]), 0, 12, np.zeros(2), 0.0, include_current=True)
    crit = criticality(now, now_valid, ego[0], ego_valid[0], ego_speed=20.0)
    # car 1: closest valid frame t=1.0: ego at 20, gap 30 - 20 - 5 = 5 m; scale 2 s * 20 m/s = 40 m
    np.testing.assert_allclose(crit, [1 - 5 / 40, 0.0])


# --- determinism and config ---------------------------------------------------------------------------------
def test_same_seeds_give_identical_tensors(dataset, tmp_path):
    config = tiny_config("nominal_val.episodes=0", "adversarial_val.episodes=0")
    collect(config, tmp_path / "again")
    a, b = load_split(dataset, "nominal-train"), load_split(tmp_path / "again", "nominal-train")
    for key in a.keys(include_nested=True, leaves_only=True):
        assert torch.equal(a.get(key), b.get(key)), key


def test_seed_ranges_must_be_disjoint():
    with pytest.raises(ConfigError, match="overlap"):
        check_collect_config(tiny_config("nominal_val.seed_offset=1"))
    assert [j.scenario for j in plan_jobs(tiny_config())][-2:] == ["cut-in", "sudden-brake"]


# --- reader errors ------------------------------------------------------------------------------------------
def _one_line(err):
    assert len(str(err.value).splitlines()) == 1
    return str(err.value)


def test_corrupted_shard_file_is_named(dataset, tmp_path):
    root = copy_of(dataset, tmp_path)
    target = root / "nominal-val" / "shard-00000" / "agents.memmap"
    with open(target, "r+b") as fh:
        fh.truncate(100)
    for verify in (True, False):  # sizes are checked even on the fast path
        with pytest.raises(DatasetError) as err:
            load_split(root, "nominal-val", verify=verify)
        assert str(target) in _one_line(err)


def test_checksum_mismatch_is_named(dataset, tmp_path):
    root = copy_of(dataset, tmp_path)
    target = root / "nominal-val" / "shard-00000" / "ego_status.memmap"
    raw = bytearray(target.read_bytes())
    raw[0] ^= 0x01  # same size, one bit flipped: only the checksum can see it
    target.write_bytes(bytes(raw))
    with pytest.raises(DatasetError) as err:
        load_split(root, "nominal-val")
    assert str(target) in _one_line(err) and "sha256" in str(err.value)
    load_split(root, "nominal-val", verify=False)  # the fast path skips checksums by design


def test_nan_in_a_shard_is_named(dataset, tmp_path):
    root = copy_of(dataset, tmp_path)
    target = root / "nominal-val" / "shard-00000" / "critical.memmap"
    values = np.fromfile(target, dtype=np.float32)
    values[3] = np.nan
    values.tofile(target)
    with pytest.raises(DatasetError) as err:
        load_split(root, "nominal-val", verify=False)
    assert "shard-00000" in _one_line(err) and "critical" in str(err.value) and "non-finite" in str(err.value)


def test_other_format_version_is_refused(dataset, tmp_path):
    root = copy_of(dataset, tmp_path)
    manifest = json.loads((root / "manifest.json").read_text())
    manifest["format_version"] = 99
    (root / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(DatasetError) as err:
        load_split(root, "nominal-train")
    assert "manifest.json" in _one_line(err) and "99" in str(err.value)


def test_empty_and_unknown_splits_are_refused(dataset, tmp_path):
    root = copy_of(dataset, tmp_path)
    manifest = json.loads((root / "manifest.json").read_text())
    manifest["splits"]["nominal-val"].update(num_samples=0, num_episodes=0, shards=[])
    (root / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(DatasetError) as err:
        load_split(root, "nominal-val")
    assert "manifest.json" in _one_line(err) and "'nominal-val' is empty" in str(err.value)
    with pytest.raises(DatasetError, match="no split 'train'"):
        load_split(root, "train")


def test_pickled_or_foreign_metadata_is_refused(dataset, tmp_path):
    root = copy_of(dataset, tmp_path)
    meta = root / "nominal-val" / "shard-00000" / "meta.json"
    data = json.loads(meta.read_text())
    data["_type"] = "<class 'evil.Payload'>"
    meta.write_text(json.dumps(data))
    with pytest.raises(DatasetError) as err:
        load_split(root, "nominal-val", verify=False)
    assert str(meta) in _one_line(err)


# --- interrupted writes -------------------------------------------------------------------------------------
def test_interrupted_write_leaves_no_half_shard(dataset, tmp_path, monkeypatch):
    td = load_split(dataset, "nominal-val")
    root = tmp_path / "broken"

    def crash(self, prefix, *a, **k):
        (prefix / "agents.memmap").parent.mkdir(parents=True, exist_ok=True)
        (prefix / "agents.memmap").write_bytes(b"half")
        raise KeyboardInterrupt

    monkeypatch.setattr(type(td), "memmap_", crash)
    with pytest.raises(KeyboardInterrupt):
        write_shard(root, "nominal-val", 0, td)
    monkeypatch.undo()
    assert not (root / "nominal-val" / "shard-00000").exists()
    assert [p.name.startswith(".tmp-") for p in (root / "nominal-val").iterdir()] == [True]
    with pytest.raises(DatasetError, match="no manifest"):
        load_split(root, "nominal-val")
    assert len(remove_stale_temp(root)) == 1 and not any((root / "nominal-val").iterdir())
    (root / "nominal-val" / "shard-00000").mkdir()  # a whole shard left by a run killed before its manifest
    with pytest.raises(DatasetError, match="unfinished collection"):
        collect(tiny_config(), root)


def test_reader_ignores_temp_dirs_and_collect_refuses_a_finished_dataset(dataset, tmp_path):
    root = copy_of(dataset, tmp_path)
    (root / "nominal-val" / ".tmp-shard-00001-999").mkdir()
    assert load_split(root, "nominal-val").batch_size[0] > 0
    with pytest.raises(DatasetError, match="already exists"):
        collect(tiny_config(), root)


def test_shard_writer_closes_at_episode_boundaries(dataset, tmp_path):
    td = load_split(dataset, "nominal-val")
    flat = {k: td.get(k).numpy() for k in S.SCENE_FIELDS}
    flat.update({f"meta/{k}": td.get(("meta", k)).numpy() for k in S.META_KEYS})
    writer = ShardWriter(tmp_path, "x", shard_size=len(td) + 1)
    writer.add_episode(0, flat)
    assert not writer.shards
    writer.add_episode(1, flat)
    writer.flush()
    assert [s["num_samples"] for s in writer.shards] == [2 * len(td)] and writer.shards[0]["episodes"] == [0, 1]
