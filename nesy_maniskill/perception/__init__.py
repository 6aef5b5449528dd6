"""Perception: camera views in, probabilistic symbolic states out.

``make_translator(name)`` builds a translator (``geometric`` by default; ``oracle`` and
``noisy`` read the simulator; ``learned`` in :mod:`.learned`); a :class:`Perceiver` runs
the pipeline (sensor noise, translator, calibration, MRF, wrist-view fusion) on one env and
returns each result as a :class:`Percept`; :class:`SymbolicPerceptionWrapper` puts its
belief into every observation of a NeSy stacking env. The registry imports the built-in
translators' modules when it is first used; see :mod:`.registry` for adding one.

The names below are imported on first access (as in :mod:`nesy_maniskill.tasks`): the
translators import torch and ManiSkill, which a light submodule (the ``generate-data``
and ``train`` commands' ``--help``) should not pay for.
"""

from __future__ import annotations

from nesy_maniskill.lazy import lazy_getattr

_HOMES = {
    "SCENE_CAMERA": "base",
    "WRIST_CAMERA": "base",
    "PerceptionFrame": "base",
    "Translator": "base",
    "capture_frame": "base",
    "GeometricConfig": "geometric",
    "GeometricTranslator": "geometric",
    "SensorNoise": "noise",
    "NoiseConfig": "oracle",
    "NoisyTranslator": "oracle",
    "OracleTranslator": "oracle",
    "Perceiver": "perceiver",
    "Percept": "perceiver",
    "fuse_view": "perceiver",
    "restrict": "perceiver",
    "available_translators": "registry",
    "make_translator": "registry",
    "register_translator": "registry",
    "Tracker": "tracking",
    "BeliefSpace": "wrapper",
    "SymbolicPerceptionWrapper": "wrapper",
}
"""Public name -> the submodule that defines it."""

__all__ = sorted(_HOMES)


__getattr__ = lazy_getattr(__name__, _HOMES)
