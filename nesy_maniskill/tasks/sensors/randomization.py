"""Per-episode domain randomization: the lights and the scene camera's pose.

As in ManiSkill's domain-randomization tutorial (``docs/source/user_guide/tutorials/
domain_randomization.md``; the worked example is ``envs/tasks/digital_twins/so100_arm/
grasp_cube.py``): the scene camera sits on a kinematic *mount* actor moved at every
episode, so its calibration (``get_params``) is the true, jittered one, and the lights
built in ``_load_lighting`` get new intensities and a new key-light direction. Sampling
uses the env's own per-episode generator (never torch's global RNG, which the helpers in
``mani_skill.envs.utils.randomization`` draw from), so the same seed gives the same scene.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sapien
from scipy.spatial.transform import Rotation

DEFAULT_AMBIENT = 0.3
DEFAULT_KEY_DIRECTION = (1.0, 1.0, -1.0)
"""ManiSkill's default lighting (``BaseEnv._load_lighting``): ambient 0.3 grey, a key light
along (1, 1, -1) and a fill light straight down, both white at intensity 1."""


@dataclass(frozen=True)
class DomainRandomizationConfig:
    """Ranges of the per-episode randomization (uniform unless said otherwise)."""

    camera_position_sigma: float = 0.02
    """m: std of the scene camera's offset along each world axis."""
    camera_rotation_sigma_deg: float = 2.0
    """deg: std of the scene camera's rotation about each of its own axes."""
    ambient: tuple[float, float] = (0.15, 0.45)
    """grey level of the ambient light (ManiSkill's default: 0.3)."""
    key_intensity: tuple[float, float] = (0.5, 1.5)
    fill_intensity: tuple[float, float] = (0.5, 1.5)
    key_elevation_deg: tuple[float, float] = (25.0, 80.0)
    """deg below the horizon of the key light's direction; its azimuth is uniform."""


@dataclass(frozen=True)
class Lighting:
    """One episode's lights: ambient grey, key light direction and intensity, fill intensity."""

    ambient: float
    key_direction: tuple[float, float, float]
    key_intensity: float
    fill_intensity: float


DEFAULT_LIGHTING = Lighting(DEFAULT_AMBIENT, DEFAULT_KEY_DIRECTION, 1.0, 1.0)


def sample_lighting(rng: np.random.Generator, config: DomainRandomizationConfig) -> Lighting:
    """Random ambient level, key-light direction (azimuth, elevation) and intensities."""
    azimuth = rng.uniform(0.0, 2.0 * np.pi)
    elevation = np.deg2rad(rng.uniform(*config.key_elevation_deg))
    direction = (np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), -np.sin(elevation))
    return Lighting(
        ambient=float(rng.uniform(*config.ambient)),
        key_direction=tuple(float(x) for x in direction),
        key_intensity=float(rng.uniform(*config.key_intensity)),
        fill_intensity=float(rng.uniform(*config.fill_intensity)),
    )


def jitter_pose(pose: sapien.Pose, rng: np.random.Generator, config: DomainRandomizationConfig) -> sapien.Pose:
    """``pose`` moved by a Gaussian offset (world axes) and turned by a Gaussian rotation
    vector about its own axes."""
    offset = rng.normal(0.0, config.camera_position_sigma, size=3)
    rotvec = np.deg2rad(rng.normal(0.0, config.camera_rotation_sigma_deg, size=3))
    turn = Rotation.from_rotvec(rotvec).as_quat()  # x, y, z, w
    return sapien.Pose(p=pose.p + offset) * sapien.Pose(q=pose.q) * sapien.Pose(q=[turn[3], *turn[:3]])


class SceneLights:
    """The lights of a randomized scene, kept so each episode can set them anew."""

    def __init__(self, scene: sapien.Scene, shadow: bool) -> None:
        self._scene = scene
        self._key = self._directional(shadow)
        self._key.shadow_half_size = 5  # as ManiSkill's default key light
        self._fill = self._directional(False)
        self._fill.pose = sapien.Pose(q=sapien.math.shortest_rotation([1, 0, 0], [0, 0, -1]))
        self.apply(DEFAULT_LIGHTING)

    def _directional(self, shadow: bool) -> sapien.render.RenderDirectionalLightComponent:
        entity = sapien.Entity()
        entity.name = "directional_light"
        light = sapien.render.RenderDirectionalLightComponent()
        entity.add_component(light)
        light.shadow = shadow
        light.shadow_map_size = 2048
        self._scene.add_entity(entity)
        return light

    def apply(self, lighting: Lighting) -> None:
        self._scene.render_system.ambient_light = [lighting.ambient] * 3
        self._key.color = [lighting.key_intensity] * 3
        self._key.pose = sapien.Pose(q=sapien.math.shortest_rotation([1, 0, 0], lighting.key_direction))
        self._fill.color = [lighting.fill_intensity] * 3
