"""A gymnasium wrapper that adds the robot's belief to every observation.

``SymbolicPerceptionWrapper(env)`` renders the scene camera on reset and step (via the
env's on-demand ``capture``, so it works in every obs mode: create the env with
``obs_mode="none"`` or ``"state_dict"`` to skip ManiSkill's own rendering), adds sensor
noise, runs the translator, calibrates the translator's probabilities and refines them
with the atom MRF, and returns the belief as ``obs["symbolic"]``; timings and the BP
report go to ``info["perception"]``.

Order of the pipeline, and why: calibration maps the translator's raw probabilities to
honest ones *before* the MRF, because the MRF weighs evidence against constraints and
only calibrated evidence has the right weight; thresholds (if given) only produce the
deterministic reading ``info["perception"]["state"]``.

Observation space: a ``gymnasium.spaces.Dict`` of the env's entries plus
``"symbolic": BeliefSpace()``. A belief is a variable-size structured object (its object
list changes per episode), which no fixed-shape gymnasium space describes, so
:class:`BeliefSpace` is a small custom space that checks and samples beliefs. When the
env's own observation is not a dict it sits under ``"observation"``.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from nesy_maniskill.perception.base import (
    SCENE_CAMERA,
    WRIST_CAMERA,
    PerceptionFrame,
    Translator,
    capture_frame,
)
from nesy_maniskill.perception.noise import SensorNoise
from nesy_maniskill.perception.registry import make_translator
from nesy_maniskill.seeding import derive_rng
from nesy_maniskill.symbolic.atoms import RELATIONS, ProbabilisticSymbolicState, Relation
from nesy_maniskill.symbolic.calibration import Calibrator
from nesy_maniskill.symbolic.fusion import FusionConfig, fuse
from nesy_maniskill.symbolic.mrf import BPConfig, BPReport, MRFWeights, refine

_FUSION, _WEIGHTS, _BP = FusionConfig(), MRFWeights(), BPConfig()


class BeliefSpace(gym.Space):
    """The space of :class:`ProbabilisticSymbolicState` over 3-10 objects (see module doc)."""

    def __init__(self, min_objects: int = 3, max_objects: int = 10, seed: int | None = None):
        if not 1 <= min_objects <= max_objects:
            raise ValueError(
                f"need 1 <= min_objects <= max_objects, got {min_objects}, {max_objects}"
            )
        self.min_objects, self.max_objects = min_objects, max_objects
        super().__init__(shape=None, dtype=None, seed=seed)

    @property
    def is_np_flattenable(self) -> bool:
        return False

    def sample(self, mask: Any = None) -> ProbabilisticSymbolicState:
        """A random belief (uniform probabilities, symmetric where the relation is)."""
        n = int(self.np_random.integers(self.min_objects, self.max_objects + 1))
        probs = {}
        for rel in RELATIONS:
            p = self.np_random.random((n,) if rel.arity == 1 else (n, n))
            if rel.arity == 2:
                if rel.symmetric:
                    p = np.triu(p, 1) + np.triu(p, 1).T
                np.fill_diagonal(p, 0.0)
            probs[rel] = p
        return ProbabilisticSymbolicState(tuple(f"o{i}" for i in range(n)), probs)

    def contains(self, x: Any) -> bool:
        return isinstance(x, ProbabilisticSymbolicState) and (
            self.min_objects <= len(x.objects) <= self.max_objects
        )

    def __repr__(self) -> str:
        return f"BeliefSpace({self.min_objects}-{self.max_objects} objects)"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, BeliefSpace) and (self.min_objects, self.max_objects) == (
            other.min_objects,
            other.max_objects,
        )


@dataclass(frozen=True)
class PerceptionInfo:
    """What one perception cost and did (``info["perception"]`` holds its ``as_dict``)."""

    translator: str
    camera: str
    ms_capture: float
    ms_translate: float
    ms_mrf: float
    mrf: BPReport | None
    evidence: ProbabilisticSymbolicState  # calibrated translator output, before the MRF

    def as_dict(self) -> dict[str, Any]:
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
    """Fuse a second look (e.g. :meth:`SymbolicPerceptionWrapper.perceive_wrist`) into ``belief``.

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


class SymbolicPerceptionWrapper(gym.Wrapper):
    """Adds ``obs["symbolic"]``, the belief perceived from ``camera`` (see module doc).

    ``translator`` is a registered name (``geometric``, ``noisy``, ``oracle``, ...) or a
    :class:`Translator`; ``rgb_noise_std`` (intensity levels), ``depth_noise_std``
    (metres) and ``depth_dropout`` (fraction of pixels) configure :class:`SensorNoise`;
    ``seed`` seeds the sensor noise (combined with each ``reset(seed=...)``).
    With ``perceive_on_step=False`` steps reuse the last belief (skills that step the
    physics hundreds of times can call :meth:`perceive` when they are done).
    """

    def __init__(
        self,
        env: gym.Env,
        translator: str | Translator = "geometric",
        camera: str = SCENE_CAMERA,
        rgb_noise_std: float = 2.0,
        depth_noise_std: float = 0.002,
        depth_dropout: float = 0.01,
        refine_with_mrf: bool = True,
        calibrator: Calibrator | None = None,
        thresholds: float | Mapping[Relation, float] | None = None,
        seed: int | None = None,
        perceive_on_step: bool = True,
        mrf_weights: MRFWeights = _WEIGHTS,
        bp_config: BPConfig = _BP,
        fusion: FusionConfig = _FUSION,
    ) -> None:
        super().__init__(env)
        sensors = list(getattr(self.base_env.scene, "sensors", {}))
        if camera not in sensors:
            raise ValueError(f"unknown camera {camera!r}; valid choices: {sensors}")
        if not hasattr(self.base_env, "capture"):
            raise TypeError(
                f"{type(self.base_env).__name__} has no capture(); wrap a NeSy stacking env"
            )
        self.translator = make_translator(translator) if isinstance(translator, str) else translator
        if not isinstance(self.translator, Translator):
            raise TypeError(f"translator must be a name or a Translator, got {translator!r}")
        if calibrator is not None and not isinstance(calibrator, Calibrator):
            raise TypeError(f"calibrator must be a Calibrator or None, got {calibrator!r}")
        self.camera = camera
        self.noise = SensorNoise(rgb_noise_std, depth_noise_std, depth_dropout)
        self.refine_with_mrf = bool(refine_with_mrf)
        self.calibrator = calibrator
        self.thresholds = 0.5 if thresholds is None else thresholds
        self.seed = seed
        self.perceive_on_step = bool(perceive_on_step)
        self.mrf_weights, self.bp_config, self.fusion = mrf_weights, bp_config, fusion
        self._rng = np.random.default_rng(seed)
        self.belief: ProbabilisticSymbolicState | None = None
        self.last_perception: PerceptionInfo | None = None
        self.last_frame: PerceptionFrame | None = None

        space = env.observation_space
        entries = (
            dict(space.spaces) if isinstance(space, gym.spaces.Dict) else {"observation": space}
        )
        self.observation_space = gym.spaces.Dict({**entries, "symbolic": BeliefSpace()})

    @property
    def base_env(self):
        return self.env.unwrapped

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self._rng = derive_rng(*(s for s in (self.seed, seed) if s is not None))
            self.translator.reseed(seed)
        self.perceive()
        return self._observation(obs), self._info(info)

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self.perceive_on_step or self.belief is None:
            self.perceive()
        return self._observation(obs), reward, terminated, truncated, self._info(info)

    def _observation(self, obs: Any) -> dict:
        out = dict(obs) if isinstance(obs, Mapping) else {"observation": obs}
        out["symbolic"] = self.belief
        return out

    def _info(self, info: dict) -> dict:
        info = dict(info)
        assert self.last_perception is not None and self.belief is not None
        info["perception"] = {
            **self.last_perception.as_dict(),
            "state": self.belief.threshold(self.thresholds),
        }
        return info

    # ------------------------------------------------------------------ perception
    def frame(self, camera: str | None = None, capture: Mapping | None = None) -> PerceptionFrame:
        """Render ``camera`` now (or wrap an earlier ``capture`` of it), with sensor noise,
        as the translator will see it."""
        camera = camera or self.camera
        if capture is None:
            frame = capture_frame(self.env, camera, with_env=self.translator.reads_simulator)
        else:
            base = self.base_env
            frame = PerceptionFrame.from_capture(
                capture, base.object_names, base.object_segmentation_ids(), camera=camera,
                env=base if self.translator.reads_simulator else None,
            )
        return self.noise.apply(frame, self._rng)

    def _translate(
        self, camera: str, use_mrf: bool, capture: Mapping | None = None
    ) -> tuple[ProbabilisticSymbolicState, PerceptionInfo]:
        t0 = time.perf_counter()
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
        self.last_frame = frame
        info = PerceptionInfo(
            translator=self.translator.name,
            camera=camera,
            ms_capture=1000 * (t1 - t0),
            ms_translate=1000 * (t2 - t1),
            ms_mrf=1000 * (t3 - t2),
            mrf=report,
            evidence=evidence,
        )
        return belief, info

    def perceive(self, camera: str | None = None) -> ProbabilisticSymbolicState:
        """Perceive now from ``camera`` (default: the wrapper's); becomes :attr:`belief`."""
        camera = camera or self.camera
        self._check_camera(camera)
        self.belief, self.last_perception = self._translate(camera, self.refine_with_mrf)
        return self.belief

    def perceive_wrist(self, capture: Mapping | None = None) -> ProbabilisticSymbolicState:
        """The translated (and calibrated) wrist-camera view, as evidence to fuse.

        ``capture`` is a wrist-camera capture taken earlier (e.g. by the ``look_closer``
        skill at its close viewpoint, before the arm moved away); without it the wrist
        camera renders now. The view is not MRF-refined, and does not replace
        :attr:`belief`: refined marginals are not independent evidence, so fusing them
        would count the constraints twice.
        """
        self._check_camera(WRIST_CAMERA)
        view, self.last_perception = self._translate(WRIST_CAMERA, use_mrf=False, capture=capture)
        return view

    def look_closer(self, capture: Mapping | None = None) -> ProbabilisticSymbolicState:
        """Fuse a wrist-camera view (``capture``, or one rendered now) into :attr:`belief`."""
        if self.belief is None:
            self.perceive()
        assert self.belief is not None
        self.belief = fuse_view(self.belief, self.perceive_wrist(capture), self.fusion)
        return self.belief

    def _check_camera(self, camera: str) -> None:
        sensors = list(self.base_env.scene.sensors)
        if camera not in sensors:
            raise ValueError(f"unknown camera {camera!r}; valid choices: {sensors}")
