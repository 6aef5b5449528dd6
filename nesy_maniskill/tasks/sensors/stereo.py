"""The ``stereo`` sensor: active stereo simulated on the CPU renderer.

A RealSense D400-style camera: two infrared imagers a baseline apart and a projector that
paints a dot pattern on the scene, so even textureless surfaces can be matched; depth is
``z = f B / d`` from the disparity ``d`` of the pair (Keselman et al., "Intel RealSense
Stereoscopic Depth Cameras", CVPR Workshops 2017). Here the IR pair are two extra plain
render cameras on the colour camera's own entity (the link or mount it rides on): the left
one coincident with the colour camera, so depth is registered to its pixels, the right one
``baseline`` along the camera's x axis (image right). The projector is a SAPIEN textured
light carrying the D435 pattern that ships in the sapien wheel; it is switched on only for
the IR renders, so the colour image is rendered without it. Depth comes from OpenCV's
semi-global matcher (Hirschmueller, "Stereo Processing by Semiglobal Matching and Mutual
Information", TPAMI 2008) with its left-right check, so occlusion edges, low-texture and
out-of-range pixels come back as holes (0), with the sub-pixel errors a real matcher makes.

SAPIEN's ``StereoDepthSensor`` (CUDA-only) and ManiSkill's ``StereoDepthCamera`` (broken in
3.0.1, ManiSkill issues #953, #1458) are not used. The IR cameras are not ManiSkill sensors,
so they are never rendered by ``get_obs`` and are not cameras one can name in ``capture()``.
SAPIEN's shader takes one textured light per scene, so one projector serves every camera,
moved to the camera being rendered. The IR views are wider on the left by the disparity
search range, so every colour pixel has a match and there is no invalid band at the left
border, and can be rendered ``ir_scale`` times finer than the colour image (as a D435's IR
imagers out-resolve the depth it registers to colour): SGBM's error is about 0.15-0.3 px of
disparity, i.e. ``0.15 z^2 / (f B)`` or more in depth, so the default 1.5 cuts the depth error
by a third against 1.0 (median 4.6 vs 7.1 mm on the table at 0.7 m) for about 30 % more time.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import sapien

PATTERN_DIR = Path(sapien.__file__).resolve().parent / "sensor" / "assets" / "patterns"
PATTERNS = ("d435_pattern_1070.png", "d415.png")


@dataclass(frozen=True)
class StereoConfig:
    """The simulated camera and its matcher (defaults: a D435 at this env's resolution)."""

    baseline: float = 0.05
    """m between the IR imagers (D435: 50 mm)."""
    ir_scale: float = 1.5
    """IR image size relative to the colour image (>= 1)."""
    min_depth: float = 0.15
    """m: the nearest depth matched; sets the disparity search range ``f B / min_depth``."""
    max_depth: float = 3.0
    """m: farther matches are dropped."""
    pattern: str = "d435_pattern_1070.png"
    projector_intensity: float = 1.5
    projector_fov_deg: float = 102.0
    """The D435 projector's field of view (SAPIEN's D435 preset)."""
    ir_noise_sigma: float = 2.0
    """Grey-level std of Gaussian read noise on each IR image."""
    block_size: int = 5
    uniqueness_ratio: int = 10
    speckle_window: int = 100
    speckle_range: int = 2

    def __post_init__(self) -> None:
        if self.pattern not in PATTERNS:
            raise ValueError(f"unknown projector pattern {self.pattern!r}; valid choices: {list(PATTERNS)}")
        if not (self.baseline > 0 and self.ir_scale >= 1 and 0 < self.min_depth < self.max_depth):
            raise ValueError(f"need baseline > 0, ir_scale >= 1 and 0 < min_depth < max_depth, got {self}")


@dataclass(frozen=True)
class IRGeometry:
    """Where the IR images' pixels lie relative to the colour image's."""

    width: int
    height: int
    intrinsics: np.ndarray  # (3, 3) of the IR cameras (both)
    pad: int  # extra columns on the left: the disparity search range
    scale: float
    colour_shape: tuple[int, int]  # (H, W) of the colour image

    @classmethod
    def of(cls, intrinsics: np.ndarray, width: int, height: int, config: StereoConfig) -> IRGeometry:
        """IR cameras ``ir_scale`` finer than the colour camera ``intrinsics`` (same field of
        view), widened on the left by the disparity range, a multiple of 16 as SGBM needs."""
        s = config.ir_scale
        pad = int(np.ceil(intrinsics[0, 0] * s * config.baseline / config.min_depth / 16.0) * 16)
        k = np.array(intrinsics, dtype=np.float64, copy=True)
        k[0, 0] *= s
        k[1, 1] *= s
        k[0, 2] = (k[0, 2] + 0.5) * s - 0.5 + pad  # pixel centres line up with the colour image's
        k[1, 2] = (k[1, 2] + 0.5) * s - 0.5
        return cls(round(width * s) + pad, round(height * s), k, pad, s, (height, width))

    def to_colour_grid(self, ir_image: np.ndarray) -> np.ndarray:
        """The IR-left-frame image sampled at the colour image's pixel centres (nearest)."""
        h, w = self.colour_shape
        cols = np.clip(np.round((np.arange(w) + 0.5) * self.scale - 0.5).astype(int) + self.pad, 0, self.width - 1)
        rows = np.clip(np.round((np.arange(h) + 0.5) * self.scale - 0.5).astype(int), 0, self.height - 1)
        return ir_image[np.ix_(rows, cols)]


def sgbm_depth(left: np.ndarray, right: np.ndarray, geometry: IRGeometry, config: StereoConfig) -> np.ndarray:
    """Depth (m, 0 = no match) on the colour grid from a rectified uint8 IR pair."""
    b = config.block_size
    matcher = cv2.StereoSGBM_create(
        minDisparity=0,
        numDisparities=geometry.pad,
        blockSize=b,
        P1=8 * b * b,
        P2=32 * b * b,
        disp12MaxDiff=1,
        uniquenessRatio=config.uniqueness_ratio,
        speckleWindowSize=config.speckle_window,
        speckleRange=config.speckle_range,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    )
    disparity = geometry.to_colour_grid(matcher.compute(left, right).astype(np.float32) / 16.0)
    valid = disparity > 0
    depth = np.where(valid, geometry.intrinsics[0, 0] * config.baseline / np.where(valid, disparity, 1.0), 0.0)
    depth[(depth < config.min_depth) | (depth > config.max_depth)] = 0.0
    return depth.astype(np.float32)


def to_grey(picture: np.ndarray, rng: np.random.Generator, sigma: float) -> np.ndarray:
    """An IR camera's grey image from the renderer's RGBA (uint8, or float in [0, 1] with
    the ``default`` shader), with Gaussian read noise."""
    rgb = picture[..., :3] if picture.dtype == np.uint8 else np.clip(picture[..., :3] * 255.0, 0.0, 255.0)
    grey = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY).astype(np.float32)
    grey += rng.standard_normal(grey.shape, dtype=np.float32) * np.float32(sigma)
    return np.clip(np.rint(grey), 0, 255).astype(np.uint8)


class Projector:
    """The scene's one dot-pattern projector, dark except while an IR pair is rendered."""

    def __init__(self, scene: sapien.Scene, config: StereoConfig) -> None:
        self._light = sapien.render.RenderTexturedLightComponent()
        self._light.color = [0.0, 0.0, 0.0]
        fov = float(np.deg2rad(config.projector_fov_deg))
        self._light.inner_fov = fov
        self._light.outer_fov = fov
        self._light.texture = sapien.render.RenderTexture2D(str(PATTERN_DIR / config.pattern))
        self._entity = sapien.Entity()
        self._entity.name = "stereo_projector"
        self._entity.add_component(self._light)
        scene.add_entity(self._entity)
        self._intensity = config.projector_intensity

    def shine(self, pose: sapien.Pose) -> None:
        self._entity.set_pose(pose)
        self._light.color = [self._intensity] * 3

    def off(self) -> None:
        self._light.color = [0.0, 0.0, 0.0]


class StereoRig:
    """The IR pair of one colour camera, on the colour camera's own entity."""

    def __init__(self, colour: sapien.render.RenderCameraComponent, config: StereoConfig) -> None:
        self.colour = colour
        self.config = config
        self.geometry = IRGeometry.of(colour.get_intrinsic_matrix(), colour.width, colour.height, config)
        k = self.geometry.intrinsics
        self.cameras = []
        for offset in (0.0, -config.baseline):  # SAPIEN camera frame: x forward, y left
            cam = sapien.render.RenderCameraComponent(self.geometry.width, self.geometry.height)
            cam.set_perspective_parameters(colour.near, colour.far, k[0, 0], k[1, 1], k[0, 2], k[1, 2], 0.0)
            cam.local_pose = colour.local_pose * sapien.Pose(p=[0.0, offset, 0.0])
            cam.name = f"{colour.name}_ir_{'left' if offset == 0 else 'right'}"
            colour.entity.add_component(cam)
            self.cameras.append(cam)

    @property
    def projector_pose(self) -> sapien.Pose:
        """Midway between the imagers, facing as the camera does."""
        return self.colour.entity_pose * self.colour.local_pose * sapien.Pose(p=[0.0, -self.config.baseline / 2, 0.0])

    def render(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """The (left, right) grey IR images; the scene's render state must be current."""
        left, right = self.cameras
        for cam in self.cameras:
            cam.take_picture()
        sigma = self.config.ir_noise_sigma
        return to_grey(left.get_picture("Color"), rng, sigma), to_grey(right.get_picture("Color"), rng, sigma)


class StereoSensor:
    """Active stereo for the named colour cameras: one projector, one IR pair per camera."""

    def __init__(
        self, scene: sapien.Scene, cameras: dict[str, sapien.render.RenderCameraComponent], config: StereoConfig
    ) -> None:
        self._scene = scene
        self.config = config
        self.projector = Projector(scene, config)
        self.rigs = {uid: StereoRig(cam, config) for uid, cam in cameras.items()}

    def depth(self, camera: str, rng: np.random.Generator) -> np.ndarray:
        """Render ``camera``'s IR pair under the projector and match it: depth (m, 0 = none)
        registered to the colour image. The projector is dark again on return."""
        rig = self.rigs[camera]
        self.projector.shine(rig.projector_pose)
        self._scene.update_render()
        try:
            left, right = rig.render(rng)
        finally:
            self.projector.off()  # a light's colour needs no update_render, its pose does
        return sgbm_depth(left, right, rig.geometry, self.config)
