"""The ``ns-vqa`` baseline: learned-rgbd's detector and attribute network with plain
0.5 thresholds (the shipped learned-rgbd checkpoint)."""

from __future__ import annotations

import numpy as np
import pytest

from nesy_maniskill.perception import make_translator
from nesy_maniskill.perception.baselines.nsvqa import NSVQATranslator
from nesy_maniskill.perception.learned.reading import SceneDataset
from nesy_maniskill.perception.learned.sensor_reading import sensor_scene
from nesy_maniskill.symbolic.atoms import RELATIONS

pytestmark = [pytest.mark.slow, pytest.mark.ycb]


def test_a_deterministic_state_without_calibration(baseline_data):
    root, _ = baseline_data
    tr = make_translator("ns-vqa")
    assert isinstance(tr, NSVQATranslator) and tr.privileged is False
    assert tr.calibrator is None and tr.on_geometry is None  # no temperatures, no On check
    dataset = SceneDataset(root)
    named = total = 0
    for i in range(4):
        frame, _ = sensor_scene(dataset, i)
        belief = tr.translate(frame)
        assert belief.objects == frame.object_names
        seen = np.array([n in belief.estimates for n in frame.object_names])
        named, total = named + seen.sum(), total + len(seen)
        for rel in RELATIONS:
            p = np.asarray(belief.probs[rel])
            mask = seen if rel.arity == 1 else seen[:, None] & seen[None] & ~np.eye(len(seen), dtype=bool)
            assert set(np.unique(p[mask])) <= {0.0, 1.0}
        raw = make_translator("ns-vqa", deterministic=False).translate(frame)
        assert set(raw.estimates) == set(belief.estimates)
        for rel in RELATIONS:  # the state is the raw probabilities thresholded at 0.5
            p, q = np.asarray(raw.probs[rel]), np.asarray(belief.probs[rel])
            mask = seen if rel.arity == 1 else seen[:, None] & seen[None] & ~np.eye(len(seen), dtype=bool)
            assert np.array_equal(q[mask], (p[mask] > 0.5).astype(float))
    assert named >= 0.8 * total  # every object with depth in its box is named


def test_bad_settings_name_the_problem():
    with pytest.raises(ValueError, match="deterministic must be True or False"):
        make_translator("ns-vqa", deterministic="yes")
    with pytest.raises(ValueError, match="device"):
        make_translator("ns-vqa", device="gpu0")
