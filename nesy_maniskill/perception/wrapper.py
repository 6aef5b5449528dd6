"""A gymnasium wrapper that adds the robot's belief to every observation.

``SymbolicPerceptionWrapper(env)`` is a thin adapter over a
:class:`~nesy_maniskill.perception.perceiver.Perceiver` for users of the gymnasium API
(the evaluator's runner uses the perceiver directly). It perceives on reset and step
(via the env's on-demand ``capture``, so it works in every obs mode: create the env
with ``obs_mode="none"`` or ``"state_dict"`` to skip ManiSkill's own rendering) and
returns the belief as ``obs["symbolic"]``; the newest :class:`Percept`'s timings, BP
report and evidence go to ``info["perception"]``. Thresholds (if given) only produce
the deterministic reading ``info["perception"]["state"]``.

Observation space: a ``gymnasium.spaces.Dict`` of the env's entries plus
``"symbolic": BeliefSpace()``. A belief is a variable-size structured object (its object
list changes per episode), which no fixed-shape gymnasium space describes, so
:class:`BeliefSpace` is a small custom space that checks and samples beliefs. When the
env's own observation is not a dict it sits under ``"observation"``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from nesy_maniskill.perception.base import SCENE_CAMERA, WRIST_CAMERA, Translator
from nesy_maniskill.perception.noise import CAMERA_NOISE, SensorNoise
from nesy_maniskill.perception.perceiver import Perceiver, Percept
from nesy_maniskill.symbolic.atoms import RELATIONS, ProbabilisticSymbolicState, Relation
from nesy_maniskill.symbolic.calibration import Calibrator
from nesy_maniskill.symbolic.fusion import FusionConfig
from nesy_maniskill.symbolic.mrf import BPConfig, MRFWeights
from nesy_maniskill.tasks.capture import CameraCapture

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
        rgb_noise_std: float = CAMERA_NOISE.rgb_std,
        depth_noise_std: float = CAMERA_NOISE.depth_std,
        depth_dropout: float = CAMERA_NOISE.depth_dropout,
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
        self.perceiver = Perceiver(
            env, translator, camera, SensorNoise(rgb_noise_std, depth_noise_std, depth_dropout),
            refine_with_mrf, calibrator, seed, mrf_weights, bp_config, fusion,
        )
        self.thresholds = 0.5 if thresholds is None else thresholds
        self.perceive_on_step = bool(perceive_on_step)
        self.belief: ProbabilisticSymbolicState | None = None
        self.percept: Percept | None = None
        """The newest percept: what the next ``info["perception"]`` reports."""

        space = env.observation_space
        entries = (
            dict(space.spaces) if isinstance(space, gym.spaces.Dict) else {"observation": space}
        )
        self.observation_space = gym.spaces.Dict({**entries, "symbolic": BeliefSpace()})

    @property
    def base_env(self):
        return self.env.unwrapped

    @property
    def translator(self) -> Translator:
        return self.perceiver.translator

    @property
    def camera(self) -> str:
        return self.perceiver.camera

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self.perceiver.reseed(seed)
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
        assert self.percept is not None and self.belief is not None
        info["perception"] = {**self.percept.as_dict(), "state": self.belief.threshold(self.thresholds)}
        return info

    # ------------------------------------------------------------------ perception
    def perceive(self, camera: str | None = None) -> ProbabilisticSymbolicState:
        """Perceive now from ``camera`` (default: the wrapper's); becomes :attr:`belief`."""
        self.percept = self.perceiver.perceive(camera)
        self.belief = self.percept.belief
        return self.belief

    def perceive_wrist(self, capture: CameraCapture | None = None) -> ProbabilisticSymbolicState:
        """The translated (and calibrated) wrist-camera view, as evidence to fuse
        (:meth:`Perceiver.view`); it does not replace :attr:`belief`."""
        self.percept = self.perceiver.view(WRIST_CAMERA, capture)
        return self.percept.belief

    def look_closer(self, capture: CameraCapture | None = None) -> ProbabilisticSymbolicState:
        """Fuse a wrist-camera view (``capture``, or one rendered now) into :attr:`belief`."""
        if self.belief is None:
            self.perceive()
        assert self.belief is not None
        self.percept = self.perceiver.look_closer(self.belief, capture)
        self.belief = self.percept.belief
        return self.belief
