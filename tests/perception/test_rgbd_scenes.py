"""The ``rgbd`` translator on rendered YCB scenes: identity accuracy on held-out crops,
relation F1 against the simulator's truth, and that nothing but the sensors is read; on
the primitive stand-ins, that it reads them with their own identity model as well.

One env for the module (shader compilation costs ~20 s); the scenes' reset seeds are
not among the identity classifier's training seeds (``derive_seed(0, "rgbd-identity-crops", i)``).
"""

from __future__ import annotations

import dataclasses
import itertools

import gymnasium as gym
import numpy as np
import pytest

import nesy_maniskill  # noqa: F401  (registers the envs)
from nesy_maniskill.jobs.train_identity import label_segments
from nesy_maniskill.perception.base import PerceptionFrame
from nesy_maniskill.perception.registry import make_translator
from nesy_maniskill.perception.rgbd.identity import (
    CLASSES,
    MODEL_PATHS,
    NONE,
    IdentityModel,
    assign,
)
from nesy_maniskill.perception.rgbd.translator import RGBDConfig, observe
from nesy_maniskill.perception.sensing import SensorFrame, sensor_frame
from nesy_maniskill.symbolic.atoms import RELATIONS
from nesy_maniskill.symbolic.labels import paired_arrays
from nesy_maniskill.symbolic.thresholds import precision_recall_f1
from nesy_maniskill.tasks.objects import CATALOGUE

SEEDS = (7001, 7002, 7003, 7004)


@pytest.fixture(scope="module")
def scenes():
    """(frame, capture, truth, seg ids, specs) of each held-out scene."""
    env = gym.make("NeSySimpleStack-v1", obs_mode="none", object_set="ycb", num_objects=(5, 9))
    out = []
    for seed in SEEDS:
        env.reset(seed=seed)
        base = env.unwrapped
        cap = base.capture(("base_camera",))["base_camera"]
        out.append((sensor_frame(env, cap), cap, base.symbolic_state(), base.object_segmentation_ids(), dict(base.object_specs)))
    yield env, out
    env.close()


@pytest.mark.ycb
def test_identity_accuracy_on_held_out_crops(scenes):
    _, data = scenes
    model = IdentityModel.load()
    hits, n = 0, 0
    for frame, cap, _, ids, specs in data:
        obs = observe(frame, RGBDConfig())
        labels = label_segments(obs, cap.segmentation, ids, specs, purity=0.8)
        models = tuple(s.model_id for s in frame.catalogue)
        probs = model.probabilities(obs.features, models)
        for p, lab in zip(probs, labels, strict=True):
            if lab is None:
                continue
            n += 1
            hits += (*models, NONE)[int(np.argmax(p))] == CLASSES[lab]
    assert n >= 20
    assert hits / n >= 0.9, f"identity accuracy {hits}/{n}"


@pytest.mark.ycb
def test_relations_against_the_simulators_truth(scenes):
    _, data = scenes
    tr = make_translator("rgbd")
    beliefs = [tr.translate(frame) for frame, *_ in data]
    truths = [truth for _, _, truth, _, _ in data]
    pairs = paired_arrays(beliefs, truths)
    p = np.concatenate([a for a, _ in pairs.values()])
    y = np.concatenate([b for _, b in pairs.values()])
    _, _, f1 = precision_recall_f1(p > 0.5, y)
    assert f1 >= 0.9
    seen = np.mean([len(b.estimates) / len(b.objects) for b in beliefs])
    assert seen >= 0.8


@pytest.mark.ycb
def test_found_objects_are_identified_with_their_own_pixels(scenes):
    _, data = scenes
    tr = make_translator("rgbd")
    right, found, total = 0, 0, 0
    for frame, cap, _, ids, _ in data:
        masks = tr.identified(frame)
        assert set(masks) == set(tr.translate(frame).estimates)
        total += len(frame.object_names)
        for name, mask in masks.items():
            found += 1
            owner = np.bincount(cap.segmentation[mask].ravel()).argmax()
            right += owner == ids[name]
    assert found >= 0.9 * total and right >= 0.95 * found, (right, found, total)


@pytest.mark.ycb
def test_output_ignores_segmentation_and_never_touches_the_env(scenes, monkeypatch):
    env, data = scenes
    frame, cap, *_ = data[0]
    ids = np.unique(cap.segmentation)
    perm = dict(zip(ids.tolist(), np.random.default_rng(0).permutation(ids).tolist(), strict=True))
    permuted = dataclasses.replace(cap, segmentation=np.vectorize(perm.get)(cap.segmentation).astype(np.int32))
    assert not np.array_equal(permuted.segmentation, cap.segmentation)
    frame_p = SensorFrame.from_capture(permuted, frame.object_names, frame.catalogue)

    def forbidden(*_, **__):
        raise AssertionError("the rgbd translator read the simulator")

    cls = type(env.unwrapped)
    for name in ("capture", "object_poses", "object_boxes", "object_segmentation_ids", "symbolic_state",
                 "object_contacts", "catalogue", "robot_body"):
        monkeypatch.setattr(cls, name, forbidden)
    tr = make_translator("rgbd")
    a, b = tr.translate(frame), tr.translate(frame_p)
    assert a.objects == b.objects == frame.object_names
    for rel in RELATIONS:
        np.testing.assert_array_equal(a.probs[rel], b.probs[rel])
    assert a.estimates == b.estimates


@pytest.mark.ycb
def test_an_object_not_in_view_is_unseen_not_guessed(scenes):
    _, data = scenes
    frame = data[1][0]
    absent = next(s for s in CATALOGUE if s not in frame.catalogue)
    extra = dataclasses.replace(
        frame, object_names=(*frame.object_names, "o99"), catalogue=(*frame.catalogue, absent)
    )
    belief = make_translator("rgbd").translate(extra)
    k = belief.index("o99")
    assert "o99" not in belief.estimates
    for rel in RELATIONS:
        p = np.asarray(belief.probs[rel])
        row = p[k] if rel.arity == 1 else np.r_[np.delete(p[k], k), np.delete(p[:, k], k)]
        np.testing.assert_allclose(row, 0.5, atol=0.02)


def test_rgbd_is_sensor_only_and_says_so():
    tr = make_translator("rgbd")
    assert tr.privileged is False and tr.reads_simulator is False
    frame = PerceptionFrame(
        rgb=np.zeros((4, 4, 3), np.uint8), depth=np.ones((4, 4), np.float32),
        segmentation=np.zeros((4, 4), np.int32), intrinsics=np.eye(3), cam2world=np.eye(4),
        object_names=(), seg_ids=(),
    )
    with pytest.raises(TypeError, match="SensorFrame"):
        tr.translate(frame)


def test_the_stand_ins_are_read_with_their_own_identity_model(primitive_env):
    """Without the YCB models a newcomer gets the flat-coloured stand-ins: the catalogue
    says so, and rgbd names and relates them from the sensors as it does the YCB models."""
    tr = make_translator("rgbd")
    beliefs, truths, right, found, total = [], [], 0, 0, 0
    for seed in SEEDS:
        primitive_env.reset(seed=seed)
        base = primitive_env.unwrapped
        cap = base.capture(("base_camera",))["base_camera"]
        frame = sensor_frame(primitive_env, cap)
        assert tr.identity(frame) is tr.identities["primitive"]
        beliefs.append(tr.translate(frame))
        truths.append(base.symbolic_state())
        ids = base.object_segmentation_ids()
        total += len(frame.object_names)
        for name, mask in tr.identified(frame).items():
            found += 1
            right += np.bincount(cap.segmentation[mask].ravel()).argmax() == ids[name]
    assert found >= 0.9 * total and right >= 0.95 * found, (right, found, total)
    pairs = paired_arrays(beliefs, truths)
    p = np.concatenate([a for a, _ in pairs.values()])
    y = np.concatenate([b for _, b in pairs.values()])
    assert precision_recall_f1(p > 0.5, y)[2] >= 0.9


def test_the_identity_model_is_chosen_by_the_catalogues_looks(primitive_env):
    primitive_env.reset(seed=SEEDS[0])
    frame = sensor_frame(primitive_env, primitive_env.unwrapped.capture(("base_camera",))["base_camera"])
    tr = make_translator("rgbd")
    as_ycb = tuple(dataclasses.replace(s, looks="ycb") for s in frame.catalogue)
    assert tr.identity(dataclasses.replace(frame, catalogue=as_ycb)) is tr.identities["ycb"]
    mixed = (as_ycb[0], *frame.catalogue[1:])
    with pytest.raises(ValueError, match="mixes looks"):
        tr.identity(dataclasses.replace(frame, catalogue=mixed))


@pytest.mark.parametrize("looks", sorted(MODEL_PATHS))
def test_identity_model_round_trips_without_pickle(tmp_path, looks):
    model = IdentityModel.load(MODEL_PATHS[looks])
    path = tmp_path / "id.npz"
    model.save(path)
    with np.load(path, allow_pickle=False) as data:
        assert set(data.files) == {"mean", "scale", "coef", "intercept", "temperature", "classes"}
    again = IdentityModel.load(path)
    x = np.random.default_rng(0).normal(size=(3, len(model.mean)))
    models = ("003_cracker_box", "077_rubiks_cube")
    p = again.probabilities(x, models)
    assert p.shape == (3, 3)
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    np.testing.assert_allclose(p, model.probabilities(x, models))
    with pytest.raises(ValueError, match="not known"):
        model.probabilities(x, ("999_teapot",))
    with pytest.raises(FileNotFoundError, match="train_identity"):
        IdentityModel.load(tmp_path / "missing.npz")


def _exact_marginals(p: np.ndarray, miss: float) -> np.ndarray:
    """Marginals of the assignment distribution of ``assign`` by enumeration."""
    s, n = p.shape[0], p.shape[1] - 1
    q, z = np.zeros((s, n)), 0.0
    for a in itertools.product(range(-1, n), repeat=s):
        used = [x for x in a if x >= 0]
        if len(used) != len(set(used)):
            continue
        w = np.prod([p[i, x] if x >= 0 else p[i, n] for i, x in enumerate(a)]) * miss ** (n - len(used))
        z += w
        for i, x in enumerate(a):
            if x >= 0:
                q[i, x] += w
    return q / z


def test_soft_assignment_approximates_the_assignment_marginals():
    rng = np.random.default_rng(0)
    errors = []
    for _ in range(60):
        s, n = rng.integers(1, 5, size=2)
        p = rng.dirichlet(np.full(n + 1, 0.3), s)
        q = assign(p, 0.1)
        assert np.all(q.sum(axis=0) <= 1 + 1e-9) and np.all(q.sum(axis=1) <= 1 + 1e-9)
        errors.append(np.abs(q - _exact_marginals(p, 0.1)).max())
    assert np.mean(errors) < 0.05 and np.percentile(errors, 90) < 0.12
    # confident and distinct claims stay; rival claims share one object
    q = assign(np.array([[0.97, 0.01, 0.02], [0.02, 0.96, 0.02]]))
    assert q[0, 0] > 0.9 and q[1, 1] > 0.9
    rival = np.array([[0.9, 0.01, 0.09], [0.9, 0.01, 0.09]])
    q = assign(rival)
    assert q[0, 0] == pytest.approx(q[1, 0]) and q[:, 0].sum() <= 1.0
    np.testing.assert_allclose(q, _exact_marginals(rival, 0.1), atol=0.05)
    # probabilities at the floor of float precision (a sharp classifier) stay finite
    sharp = np.array([[1.0, 1e-40, 1e-40], [1e-40, 1.0, 1e-40], [1e-40, 1e-40, 1.0]])
    q = assign(sharp)
    assert np.all(np.isfinite(q)) and q[0, 0] > 0.99 and q[1, 1] > 0.99 and q[2].sum() < 1e-6


@pytest.mark.ycb
def test_rgbd_inside_the_wrapper(scenes):
    from nesy_maniskill.perception import SymbolicPerceptionWrapper

    env, _ = scenes
    wrapped = SymbolicPerceptionWrapper(env, translator="rgbd", seed=0)
    obs, info = wrapped.reset(seed=7005)
    belief = obs["symbolic"]
    assert belief.objects == env.unwrapped.object_names
    assert info["perception"]["translator"] == "rgbd"
    assert isinstance(wrapped.percept.frame, SensorFrame)
    assert len(belief.estimates) >= len(belief.objects) - 1
    obs, *_ = wrapped.step(np.zeros(wrapped.action_space.shape, dtype=np.float32))
    assert obs["symbolic"].objects == belief.objects
