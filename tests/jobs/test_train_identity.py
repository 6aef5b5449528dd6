"""``train_identity``: the object set it renders decides the looks its crops have.

A few primitive scenes at the noisy sensor with domain randomization (the shipped
stand-ins' model was fitted on such crops, from other seeds): their crops are labelled
with the catalogue's models and the shipped stand-ins' model names them.
"""

from __future__ import annotations

import numpy as np
import pytest

from nesy_maniskill.jobs.train_identity import main, render_crops, restricted_accuracy
from nesy_maniskill.perception.rgbd.identity import MODEL_PATHS, IdentityModel


def test_primitive_crops_are_named_by_the_stand_ins_model():
    crops = render_crops(4, ("noisy",), seed=123, domain_randomization=True, object_set="primitive")
    assert len(crops.models) == 4 and len(crops.y) >= 10
    everything = np.ones(len(crops.y), dtype=bool)
    assert restricted_accuracy(IdentityModel.load(MODEL_PATHS["primitive"]), crops, everything) >= 0.9


def test_unknown_object_set_is_refused():
    with pytest.raises(SystemExit):
        main(["--object-set", "teapots"])
