"""Perception: camera views in, probabilistic symbolic states out.

``make_translator(name)`` builds a translator (``geometric`` by default; ``oracle`` and
``noisy`` read the simulator; ``learned`` in :mod:`.learned`); a :class:`Perceiver` runs
the pipeline (sensor noise, translator, calibration, MRF, wrist-view fusion) on one env and
returns each result as a :class:`Percept`; :class:`SymbolicPerceptionWrapper` puts its
belief into every observation of a NeSy stacking env. Importing the package imports the
built-in translators' modules, which register them; see :mod:`.registry` for adding one.
"""

import nesy_maniskill.perception.learned.translator  # noqa: F401  (registers ``learned``)
from nesy_maniskill.perception.base import (
    SCENE_CAMERA,
    WRIST_CAMERA,
    PerceptionFrame,
    Translator,
    capture_frame,
)
from nesy_maniskill.perception.geometric import GeometricConfig, GeometricTranslator
from nesy_maniskill.perception.noise import SensorNoise
from nesy_maniskill.perception.oracle import NoiseConfig, NoisyTranslator, OracleTranslator
from nesy_maniskill.perception.perceiver import Perceiver, Percept, fuse_view, restrict
from nesy_maniskill.perception.registry import (
    available_translators,
    make_translator,
    register_translator,
)
from nesy_maniskill.perception.wrapper import BeliefSpace, SymbolicPerceptionWrapper

__all__ = [
    "SCENE_CAMERA",
    "WRIST_CAMERA",
    "BeliefSpace",
    "GeometricConfig",
    "GeometricTranslator",
    "NoiseConfig",
    "NoisyTranslator",
    "OracleTranslator",
    "Percept",
    "PerceptionFrame",
    "Perceiver",
    "SensorNoise",
    "SymbolicPerceptionWrapper",
    "Translator",
    "available_translators",
    "capture_frame",
    "fuse_view",
    "make_translator",
    "register_translator",
    "restrict",
]
