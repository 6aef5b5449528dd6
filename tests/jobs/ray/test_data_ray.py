"""``generate-data --backend ray``: two shards of two scenes rendered by two actors into
one folder, the manifest written once by the driver, and a rerun that renders only the
shard that is missing, on an actor killed once on the way."""

import json

import h5py
import numpy as np
import pytest

from nesy_maniskill.jobs.ray.cluster import RayOptions
from nesy_maniskill.jobs.ray.data_ray import ray_shard_runner
from nesy_maniskill.perception.learned.dataset import (
    GenerationConfig,
    generate,
    plan_scene,
    shard_name,
)
from nesy_maniskill.perception.learned.reading import SceneDataset

ray = pytest.importorskip("ray")
CONFIG = GenerationConfig(scenes=4, shard_size=2, seed=3, object_set="primitive", image_size=64,
                          val_fraction=0.25, test_fraction=0.25)


@pytest.mark.slow
def test_ray_renders_atomic_shards_and_a_rerun_renders_only_the_missing_one(tmp_path):
    dispatched = []
    report = generate(CONFIG, tmp_path, progress=False,
                      shards=ray_shard_runner(RayOptions(actors=2), on_dispatch=lambda k, a, _: dispatched.append(k)))
    assert report.rendered == 4 and report.skipped_shards == 0 and sorted(dispatched) == [0, 1]
    assert not ray.is_initialized()
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["complete"] and [s["file"] for s in manifest["shards"]] == [shard_name(0), shard_name(1)]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["manifest.json", shard_name(0), shard_name(1)]
    for k in (0, 1):
        with h5py.File(tmp_path / shard_name(k), "r") as f:
            plans = [plan_scene(CONFIG, i) for i in (2 * k, 2 * k + 1)]
            np.testing.assert_array_equal(f["index"][:], [p.index for p in plans])
            np.testing.assert_array_equal(f["reset_seed"][:], [p.reset_seed for p in plans])
            np.testing.assert_array_equal(f["num_objects"][:], [p.num_objects for p in plans])
            assert f["rgb"].shape == (2, 64, 64, 3)
    frame, truth = SceneDataset(tmp_path).scene(3)  # readable as any dataset
    assert frame.object_names == truth.objects

    kept = (tmp_path / shard_name(0)).stat().st_mtime_ns
    (tmp_path / shard_name(1)).unlink()
    attempts = []

    def kill_first(k, attempt, actor):
        attempts.append((k, attempt))
        if attempt == 1:
            ray.kill(actor)  # dies before it renames its shard: a fresh actor renders it again

    again = generate(CONFIG, tmp_path, progress=False,
                     shards=ray_shard_runner(RayOptions(actors=2), on_dispatch=kill_first))
    assert again.rendered == 2 and again.skipped_shards == 1 and attempts == [(1, 1), (1, 2)]
    assert (tmp_path / shard_name(0)).stat().st_mtime_ns == kept
    assert sorted(p.name for p in tmp_path.iterdir()) == ["manifest.json", shard_name(0), shard_name(1)]
    assert json.loads((tmp_path / "manifest.json").read_text())["complete"]
