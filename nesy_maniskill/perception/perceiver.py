"""The perception pipeline as one object (:class:`Perceiver`) and what one call of it
produced, as one value (:class:`Percept`).

A perceiver belongs to one env: it renders a camera (or takes a view a skill rendered,
a :class:`~nesy_maniskill.tasks.capture.CameraCapture`), wraps it as the frame its
translator may see (a privileged translator's :class:`PerceptionFrame`, or a sensor-only
translator's :class:`~nesy_maniskill.perception.sensing.SensorFrame`: images,
calibration, the robot's body and the catalogue, nothing of the simulator), adds sensor
noise when the capture is an exact render (its sensor model says so), runs the translator,
calibrates the translator's probabilities and refines them with the atom
MRF. Order of the pipeline, and why: calibration maps the translator's raw
probabilities to honest ones *before* the MRF, because the MRF weighs evidence against
constraints and only calibrated evidence has the right weight.

Every call returns a :class:`Percept` that carries the belief together with the frame
it came from, the calibrated evidence, the MRF report and the timings, so a caller
never reads any of them back from the perceiver afterwards. The perceiver keeps no
belief: fusing a close look into a belief takes that belief as an argument.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from nesy_maniskill.perception.base import SCENE_CAMERA, WRIST_CAMERA, PerceptionFrame, Translator
from nesy_maniskill.perception.noise import CAMERA_NOISE, SensorNoise
from nesy_maniskill.perception.registry import make_translator
from nesy_maniskill.perception.sensing import SensorFrame
from nesy_maniskill.seeding import derive_rng
from nesy_maniskill.symbolic.atoms import ProbabilisticSymbolicState
from nesy_maniskill.symbolic.calibration import Calibrator
from nesy_maniskill.symbolic.fusion import FusionConfig, fuse
from nesy_maniskill.symbolic.mrf import BPConfig, BPReport, MRFWeights, refine
from nesy_maniskill.tasks.capture import CameraCapture

_FUSION, _WEIGHTS, _BP = FusionConfig(), MRFWeights(), BPConfig()


@dataclass(frozen=True, eq=False)
class Percept:
    """One perception: ``belief`` (what a policy acts on), the noisy ``frame`` the
    translator saw, the calibrated translator output before the MRF (``evidence``), the
    MRF's report (``None`` without the MRF), and what each stage cost."""

    belief: ProbabilisticSymbolicState
    frame: PerceptionFrame | SensorFrame
    evidence: ProbabilisticSymbolicState
    mrf: BPReport | None
    translator: str
    ms_capture: float
    ms_translate: float
    ms_mrf: float
    added_noise: SensorNoise | None = None
    """The stand-in noise the perceiver added to the frame (an exact render's), ``None``
    where the sensor model made the images' errors itself: a figure says why depth is speckled."""

    @property
    def camera(self) -> str:
        return self.frame.camera

    @property
    def ms_total(self) -> float:
        return self.ms_capture + self.ms_translate + self.ms_mrf

    def as_dict(self) -> dict[str, Any]:
        """The timings, report and evidence as a plain dict (a gymnasium ``info`` entry)."""
        return {
            "translator": self.translator,
            "camera": self.camera,
            "ms_capture": self.ms_capture,
            "ms_translate": self.ms_translate,
            "ms_mrf": self.ms_mrf,
            "mrf": self.mrf,
            "evidence": self.evidence,
        }


def restrict(
    belief: ProbabilisticSymbolicState, names: Sequence[str]
) -> ProbabilisticSymbolicState:
    """The belief over a subset of its objects (in the order given)."""
    idx = np.array([belief.index(n) for n in names], dtype=np.intp)
    probs = {
        rel: np.asarray(p)[idx] if rel.arity == 1 else np.asarray(p)[np.ix_(idx, idx)]
        for rel, p in belief.probs.items()
    }
    estimates = {n: belief.estimates[n] for n in names if n in belief.estimates}
    return ProbabilisticSymbolicState(tuple(names), probs, estimates)


def fuse_view(
    belief: ProbabilisticSymbolicState,
    view: ProbabilisticSymbolicState,
    config: FusionConfig = _FUSION,
) -> ProbabilisticSymbolicState:
    """Fuse a second look (e.g. :meth:`Perceiver.view` of the wrist camera) into ``belief``.

    Only objects the view actually saw (an estimate with visibility above
    ``config.min_visibility``) are fused: a close look that misses an object must not
    count its uninformative 0.5s as evidence, whatever the fusion base rate.
    """
    seen = [
        n
        for n in view.objects
        if n in view.estimates and view.estimates[n].visibility > config.min_visibility
    ]
    if not seen:
        return belief
    return fuse(belief, restrict(view, seen), config)


class Perceiver:
    """The perception pipeline of one env (see module doc).

    ``translator`` is a registered name (``geometric``, ``rgbd``, ``oracle``, ...) or a
    :class:`Translator`; ``noise`` is the :class:`SensorNoise` added to every frame whose
    capture is an exact render (its sensor model says so: ``ideal``), drawn from a
    generator seeded by ``seed`` and each :meth:`reseed`. A real sensor model (``noisy``,
    ``stereo``) already delivers a sensor's errors, so nothing is added twice.
    """

    def __init__(
        self,
        env: Any,
        translator: str | Translator = "geometric",
        camera: str = SCENE_CAMERA,
        noise: SensorNoise = CAMERA_NOISE,
        refine_with_mrf: bool = True,
        calibrator: Calibrator | None = None,
        seed: int | None = None,
        mrf_weights: MRFWeights = _WEIGHTS,
        bp_config: BPConfig = _BP,
        fusion: FusionConfig = _FUSION,
    ) -> None:
        self.env = env.unwrapped
        if not hasattr(self.env, "capture"):
            raise TypeError(f"{type(self.env).__name__} has no capture(); perceive a NeSy stacking env")
        self._check_camera(camera)
        self.translator = make_translator(translator) if isinstance(translator, str) else translator
        if not isinstance(self.translator, Translator):
            raise TypeError(f"translator must be a name or a Translator, got {translator!r}")
        if calibrator is not None and not isinstance(calibrator, Calibrator):
            raise TypeError(f"calibrator must be a Calibrator or None, got {calibrator!r}")
        if not isinstance(noise, SensorNoise):
            raise TypeError(f"noise must be a SensorNoise, got {noise!r}")
        self.camera, self.noise, self.calibrator = camera, noise, calibrator
        self.refine_with_mrf = bool(refine_with_mrf)
        self.seed = seed
        self.mrf_weights, self.bp_config, self.fusion = mrf_weights, bp_config, fusion
        self._rng = np.random.default_rng(seed)

    def reseed(self, seed: int) -> None:
        """Restart the sensor noise and the translator's randomness for an episode of
        ``seed``, so its perceptions depend on its seed alone (combined with the
        perceiver's own ``seed``), not on the episodes perceived before."""
        self._rng = derive_rng(*(s for s in (self.seed, seed) if s is not None))
        self.translator.reseed(seed)

    # ------------------------------------------------------------------ perceiving
    def perceive(self, camera: str | None = None) -> Percept:
        """Render ``camera`` (default: the perceiver's) now and perceive it, MRF-refined
        if the perceiver refines."""
        return self._percept(camera or self.camera, None, self.refine_with_mrf)

    def view(self, camera: str = WRIST_CAMERA, capture: CameraCapture | None = None) -> Percept:
        """The translated and calibrated view of ``capture`` (or of ``camera`` rendered
        now), as evidence to fuse: not MRF-refined, because refined marginals are not
        independent evidence, so fusing them would count the constraints twice."""
        return self._percept(camera if capture is None else capture.camera, capture, use_mrf=False)

    def look_closer(
        self, belief: ProbabilisticSymbolicState, capture: CameraCapture | None = None
    ) -> Percept:
        """Fuse a wrist-camera view into ``belief``: ``capture`` is the view the
        ``look_closer`` skill rendered at its close viewpoint (before the arm moved away);
        without it the wrist camera renders now. The percept's belief is the fused one."""
        if capture is not None and capture.camera != WRIST_CAMERA:
            raise ValueError(f"look_closer fuses a {WRIST_CAMERA!r} view, got one of {capture.camera!r}")
        seen = self.view(WRIST_CAMERA, capture)
        return replace(seen, belief=fuse_view(belief, seen.belief, self.fusion))

    # ------------------------------------------------------------------ internals
    def frame(self, camera: str, capture: CameraCapture | None = None) -> PerceptionFrame | SensorFrame:
        """Render ``camera`` now (or wrap ``capture``), with sensor noise, as the translator
        will see it: a :class:`SensorFrame` for a sensor-only translator; a
        :class:`PerceptionFrame` for a privileged one (the simulator attached only for
        translators that read it)."""
        self._check_camera(camera)
        if capture is None:
            capture = self.env.capture((camera,))[camera]
        frame: PerceptionFrame | SensorFrame
        if self.translator.privileged:
            frame = PerceptionFrame.from_capture(
                capture, self.env.object_names, self.env.object_segmentation_ids(),
                env=self.env if self.translator.reads_simulator else None,
            )
        else:
            frame = SensorFrame.from_capture(capture, self.env.object_names, self.env.catalogue())
        return self.noise.apply(frame, self._rng) if capture.sensor.exact else frame

    def _percept(self, camera: str, capture: CameraCapture | None, use_mrf: bool) -> Percept:
        t0 = time.perf_counter()
        if capture is None:
            self._check_camera(camera)
            capture = self.env.capture((camera,))[camera]
        frame = self.frame(camera, capture)
        t1 = time.perf_counter()
        evidence = self.translator.translate(frame)
        if self.calibrator is not None:
            evidence = self.calibrator.apply(evidence)
        t2 = time.perf_counter()
        belief, report = evidence, None
        if use_mrf:
            belief, report = refine(evidence, self.mrf_weights, self.bp_config)
        t3 = time.perf_counter()
        return Percept(
            belief=belief, frame=frame, evidence=evidence, mrf=report, translator=self.translator.name,
            ms_capture=1000 * (t1 - t0), ms_translate=1000 * (t2 - t1), ms_mrf=1000 * (t3 - t2),
            added_noise=self.noise if capture.sensor.exact else None,
        )

    def _check_camera(self, camera: str) -> None:
        sensors = list(getattr(self.env.scene, "sensors", {}))
        if camera not in sensors:
            raise ValueError(f"unknown camera {camera!r}; valid choices: {sensors}")
