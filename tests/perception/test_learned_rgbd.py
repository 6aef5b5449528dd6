"""learned-rgbd end to end on rendered frames: the shipped checkpoint, the belief it gives,
and that nothing of the simulator reaches it."""

from __future__ import annotations

import ast
import dataclasses
import inspect

import numpy as np
import pytest
import torch

from nesy_maniskill.learning.checkpoint import MAX_BYTES, CheckpointError
from nesy_maniskill.perception import make_translator
from nesy_maniskill.perception.base import SCENE_CAMERA, capture_frame
from nesy_maniskill.perception.learned import sensor_features, sensor_model, sensor_translator
from nesy_maniskill.perception.learned.checkpoint import load_checkpoint
from nesy_maniskill.perception.learned.sensor_checkpoint import FORMAT, load_sensor_checkpoint
from nesy_maniskill.perception.learned.sensor_training import MIN_CONFIDENCES
from nesy_maniskill.perception.learned.sensor_translator import (
    DEFAULT_CHECKPOINT,
    LearnedRGBDTranslator,
)
from nesy_maniskill.perception.learned.translator import DEFAULT_CHECKPOINT as LEARNED_CHECKPOINT
from nesy_maniskill.perception.sensing import SensorFrame, sensor_frame
from nesy_maniskill.symbolic.atoms import RELATIONS


@pytest.fixture(scope="module")
def translator():
    return make_translator("learned-rgbd")


@pytest.fixture(scope="module")
def scene(primitive_env):
    primitive_env.reset(seed=5)
    base = primitive_env.unwrapped
    return base, base.capture((SCENE_CAMERA,))[SCENE_CAMERA]


def test_shipped_checkpoint_is_small_and_loads_weights_only():
    assert DEFAULT_CHECKPOINT.stat().st_size <= MAX_BYTES
    data = torch.load(DEFAULT_CHECKPOINT, map_location="cpu", weights_only=True)
    assert data["format"] == FORMAT and data["identity"]["min_confidence"] in MIN_CONFIDENCES
    assert set(data["identity"]["priors"]) == {rel.value for rel in RELATIONS}
    assert all(v.dtype == torch.float16 for v in data["state_dict"].values() if v.is_floating_point())
    meta = data["metadata"]
    assert {"macro_f1", "overall_ece", "identity_accuracy"} <= set(meta["test"])
    assert meta["dataset"]["generation"]["object_set"] == "ycb"
    with pytest.raises(CheckpointError, match="is not a nesy-maniskill-learned-translator"):
        load_checkpoint(DEFAULT_CHECKPOINT)  # neither translator loads the other's file
    with pytest.raises(CheckpointError, match="is not a nesy-maniskill-learned-rgbd"):
        load_sensor_checkpoint(LEARNED_CHECKPOINT)


def test_translate_gives_a_belief_over_all_names(translator, scene):
    base, capture = scene
    assert type(translator) is LearnedRGBDTranslator and translator.privileged is False
    frame = sensor_frame(base, capture)
    belief = translator.translate(frame)
    assert belief.objects == tuple(base.object_names)
    for rel in RELATIONS:
        p = np.asarray(belief.probs[rel])
        assert np.all((p >= 0) & (p <= 1))
    assert set(belief.estimates) <= set(base.object_names)
    for name, est in belief.estimates.items():
        assert est.size == frame.spec(name).size and 0 <= est.visibility <= 1
    n = len(belief.objects)
    for k, name in enumerate(belief.objects):  # an object without an estimate is unseen: 0.5
        if name not in belief.estimates:
            others = [j for j in range(n) if j != k]
            for rel in RELATIONS:
                p = np.asarray(belief.probs[rel])
                if rel.arity == 1:
                    assert p[k] == pytest.approx(0.5)
                else:
                    np.testing.assert_allclose(p[k, others], 0.5)
                    np.testing.assert_allclose(p[others, k], 0.5)
    with pytest.raises(TypeError, match="takes a SensorFrame"):
        translator.translate(capture_frame(base))


def test_objects_without_a_confident_query_are_unseen(scene):
    base, capture = scene
    strict = make_translator("learned-rgbd", min_confidence=1.0)  # q < 1 always: nothing named
    belief = strict.translate(sensor_frame(base, capture))
    assert belief.estimates == {}
    n = len(belief.objects)
    off = ~np.eye(n, dtype=bool)
    for rel in RELATIONS:
        p = np.asarray(belief.probs[rel])
        np.testing.assert_allclose(p if rel.arity == 1 else p[off], 0.5)


def test_output_unchanged_when_segmentation_ids_are_permuted(translator, scene):
    base, capture = scene
    ids = np.unique(capture.segmentation)
    perm = np.random.default_rng(0).permutation(ids)
    lut = dict(zip(ids.tolist(), perm.tolist(), strict=True))
    permuted = np.vectorize(lut.get)(capture.segmentation).astype(np.int32)
    assert not np.array_equal(permuted, capture.segmentation)
    other = dataclasses.replace(capture, segmentation=permuted)
    a = translator.translate(SensorFrame.from_capture(capture, base.object_names, base.catalogue()))
    b = translator.translate(SensorFrame.from_capture(other, base.object_names, base.catalogue()))
    for rel in RELATIONS:
        np.testing.assert_array_equal(a.probs[rel], b.probs[rel])
    assert a.estimates == b.estimates


def test_inference_code_never_reads_segmentation_poses_or_env():
    forbidden = {"segmentation", "seg_ids", "env", "unwrapped", "object_segmentation_ids",
                 "object_boxes", "symbolic_state", "object_specs", "instance", "aabb_lo", "aabb_hi"}
    for module in (sensor_translator, sensor_features, sensor_model):
        tree = ast.parse(inspect.getsource(module))
        used = {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)}
        used |= {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
        used |= {a.arg for n in ast.walk(tree) if isinstance(n, ast.arguments) for a in n.args}
        assert not used & forbidden, f"{module.__name__} uses {sorted(used & forbidden)}"
