"""The appearance features of a segment the identity classifier reads.

Colour as a hue x saturation histogram and a value histogram of the segment's pixels
(HSV, robust to the shading that changes across a face; Swain & Ballard's colour
indexing, 1991) plus the mean and spread in CIE Lab; shape as the segment's height over
its support, visible vertical extent, footprint sides, their ratio, how much of the
top face's bounding rectangle it fills (a disc fills pi/4: cans against boxes) and the
share of pixels on the top face. Run time and training compute them with this one
function, so the classifier sees at run time what it was trained on.
"""

from __future__ import annotations

import cv2
import numpy as np

from nesy_maniskill.perception.rgbd.measures import SegmentMeasure

HUE_BINS, SAT_BINS, VAL_BINS = 12, 2, 4
N_FEATURES = HUE_BINS * SAT_BINS + VAL_BINS + 6 + 7


def segment_features(rgb: np.ndarray, m: SegmentMeasure) -> np.ndarray:
    """The feature vector (N_FEATURES,) of one measured segment of image ``rgb``."""
    pix = rgb[m.rows, m.cols].reshape(-1, 1, 3)
    hsv = cv2.cvtColor(pix, cv2.COLOR_RGB2HSV_FULL).reshape(-1, 3).astype(np.float64)
    lab = cv2.cvtColor(pix, cv2.COLOR_RGB2LAB).reshape(-1, 3).astype(np.float64)
    hue = np.minimum((hsv[:, 0] * HUE_BINS / 256).astype(int), HUE_BINS - 1)
    sat = np.minimum((hsv[:, 1] * SAT_BINS / 256).astype(int), SAT_BINS - 1)
    val = np.minimum((hsv[:, 2] * VAL_BINS / 256).astype(int), VAL_BINS - 1)
    n = float(len(pix))
    hs = np.bincount(hue * SAT_BINS + sat, minlength=HUE_BINS * SAT_BINS) / n
    v = np.bincount(val, minlength=VAL_BINS) / n
    colour = np.concatenate([lab.mean(axis=0), lab.std(axis=0)]) / 100.0
    long, short = float(m.extents[0]), float(m.extents[1])
    shape = np.array([
        m.height, m.top - m.low, long, short, short / max(long, 1e-6), m.top_fill, m.up_share,
    ])
    return np.concatenate([hs, v, colour, shape])
