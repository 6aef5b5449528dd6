"""The ``ltn`` and ``predinet`` translators: sensor-only, the ``rgbd`` detector's objects
(:mod:`.features`) read by a trained relational network.

Per frame: the detector gives each object it finds its feature row and an estimate (the
``rgbd`` box: centre, size, yaw, visibility); the network gives every atom over the seen
objects a truth value; atoms about an unseen object are 0.5 and it has no estimate, as
for every sensor-only translator. With ``deterministic`` (the default) the truths are
thresholded at 0.5 into a symbolic state (1 or 0): the baselines plan on one state, as
the paper runs them, and their policies (``ltn``, ``predinet`` in
:mod:`nesy_maniskill.policies.baselines`) add no calibration, MRF or information
gathering; ``deterministic=False`` reports the fuzzy truths / probabilities themselves
(what a reliability diagram of the network would read).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from nesy_maniskill.perception.base import Translator
from nesy_maniskill.perception.baselines.checkpoint import load_baseline
from nesy_maniskill.perception.baselines.data import PAIR_RELATIONS
from nesy_maniskill.perception.baselines.features import DETECTOR, object_features
from nesy_maniskill.perception.registry import register_translator
from nesy_maniskill.perception.rgbd.translator import RGBDTranslator
from nesy_maniskill.perception.sensing import SensorFrame
from nesy_maniskill.symbolic.atoms import (
    RELATIONS,
    ObjectEstimate,
    ProbabilisticSymbolicState,
    Relation,
)
from nesy_maniskill.tasks.scenes import MAX_OBJECTS

CHECKPOINTS = Path(__file__).resolve().parents[2] / "assets" / "checkpoints"


@dataclass(frozen=True)
class BaselineConfig:
    """``checkpoint``: a ``nesy-maniskill train --model ltn|predinet`` file (empty: the
    shipped ``assets/checkpoints/<name>.pt``); ``deterministic``: threshold at 0.5."""

    checkpoint: str = ""
    deterministic: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "checkpoint", str(self.checkpoint))
        if not isinstance(self.deterministic, bool):
            raise ValueError(f"deterministic must be True or False, got {self.deterministic!r}")


def threshold_belief(probs: dict[Relation, np.ndarray], seen: np.ndarray) -> dict[Relation, np.ndarray]:
    """Atoms over seen objects to 1.0 where > 0.5, else 0.0; the rest stay (0.5, or 0 on
    the diagonal)."""
    out = {}
    for rel, p in probs.items():
        mask = seen if rel.arity == 1 else seen[:, None] & seen[None, :] & ~np.eye(len(seen), dtype=bool)
        out[rel] = np.where(mask, (p > 0.5).astype(np.float64), p)
    return out


class RelationalBaseline(Translator):
    """Detector features -> relational network -> belief (module docstring)."""

    privileged = False
    kind = ""  # the checkpoint's model kind, set by the subclasses

    def __init__(self, config: BaselineConfig = BaselineConfig()) -> None:
        path = Path(config.checkpoint) if config.checkpoint else CHECKPOINTS / f"{self.kind}.pt"
        if not path.is_file():
            raise FileNotFoundError(
                f"{self.kind} checkpoint {path} does not exist; train one with "
                f"`nesy-maniskill train --model {self.kind} --data DIR --out PATH` and pass checkpoint=PATH"
            )
        self.config = config
        self.thresholded = config.deterministic
        self.model, self.metadata = load_baseline(path, expect=self.kind)
        self.detector = RGBDTranslator(DETECTOR)

    @torch.no_grad()
    def translate(self, frame: SensorFrame) -> ProbabilisticSymbolicState:
        if not isinstance(frame, SensorFrame):
            raise TypeError(f"{self.kind} is sensor-only and reads a SensorFrame, got {type(frame).__name__}")
        names = frame.object_names
        n = len(names)
        if n > MAX_OBJECTS:
            raise ValueError(f"{self.kind} handles at most {MAX_OBJECTS} objects, got {n}")
        obj = object_features(frame, self.detector)
        feats = np.zeros((1, MAX_OBJECTS, obj.features.shape[1]), dtype=np.float32)
        seen = np.zeros((1, MAX_OBJECTS), dtype=bool)
        feats[0, :n], seen[0, :n] = obj.features, obj.seen
        pair, clear = self.model.truths(torch.from_numpy(feats), torch.from_numpy(seen))
        pair, clear = pair[0, :n, :n].double().numpy(), clear[0, :n].double().numpy()
        both = obj.seen[:, None] & obj.seen[None, :]
        eye = np.eye(n, dtype=bool)
        probs = {}
        for rel in RELATIONS:
            if rel is Relation.CLEAR:
                probs[rel] = np.where(obj.seen, clear, 0.5)
            else:
                p = pair[..., PAIR_RELATIONS.index(rel)]
                probs[rel] = np.where(eye, 0.0, np.where(both, p, 0.5))
        if self.config.deterministic:
            probs = threshold_belief(probs, obj.seen)
        estimates = {names[j]: ObjectEstimate(names[j], *obj.estimates[j]) for j in np.flatnonzero(obj.seen)}
        return ProbabilisticSymbolicState(names, probs, estimates)


@register_translator("ltn", config=BaselineConfig,
                     description="Logic Tensor Networks over rgbd's sensor-only objects, thresholded (baseline)")
class LTNTranslator(RelationalBaseline):
    kind = "ltn"


@register_translator("predinet", config=BaselineConfig,
                     description="PrediNet over rgbd's sensor-only objects, thresholded (baseline)")
class PrediNetTranslator(RelationalBaseline):
    kind = "predinet"
