"""The shared ResNet-18 backbone: its output width and strides."""

import torch

from nesy_maniskill.learning.resnet import FEATURE_DIM, ResNet18


def test_feature_map_width_and_strides():
    x = torch.zeros(1, 3, 64, 64)
    with torch.no_grad():
        assert ResNet18(32).eval()(x).shape == (1, FEATURE_DIM, 2, 2)
        assert ResNet18(16).eval()(x).shape == (1, FEATURE_DIM, 4, 4)


def test_both_strides_share_the_same_weights():
    """The dilated last stage keeps every tensor's shape: a checkpoint fits either."""
    a, b = ResNet18(32).state_dict(), ResNet18(16).state_dict()
    assert a.keys() == b.keys() and all(a[k].shape == b[k].shape for k in a)
