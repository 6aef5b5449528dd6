"""The built-in sensor models ``ideal``, ``noisy`` and ``stereo`` (see :mod:`nesy_maniskill.tasks.sensors`).

Each reads its settings from the env it serves (``env.noisy_config``, ``env.stereo_config``),
so a user tunes one env's sensor without touching the registered model.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from nesy_maniskill.tasks.capture import SCENE_CAMERA, WRIST_CAMERA, CameraCapture
from nesy_maniskill.tasks.sensors import SensorModel, register_sensor


@register_sensor("ideal", description="the renderer's colour and depth as they are")
class IdealSensor(SensorModel):
    exact = True

    def sense(self, env: Any, capture: CameraCapture, rng: np.random.Generator) -> CameraCapture:
        return capture


@register_sensor("noisy", description="Kinect-style depth noise and colour-camera noise")
class NoisySensor(SensorModel):
    def sense(self, env: Any, capture: CameraCapture, rng: np.random.Generator) -> CameraCapture:
        from nesy_maniskill.tasks.sensors.noisy import noisy_capture

        return noisy_capture(capture, rng, env.noisy_config)


@register_sensor("stereo", description="active stereo depth from two IR views, colour-camera noise")
class StereoDepthSensor(SensorModel):
    def setup(self, env: Any) -> None:
        """An IR pair on the scene and wrist cameras' own entities plus the projector."""
        from mani_skill.render.shaders import set_shader_pack

        from nesy_maniskill.tasks.sensors.stereo import StereoSensor

        sensors = env.scene.sensors
        cameras = {uid: sensors[uid].camera._render_cameras[0] for uid in (SCENE_CAMERA, WRIST_CAMERA) if uid in sensors}
        set_shader_pack(sensors[SCENE_CAMERA].config.shader_config)  # the IR pairs' too
        env._stereo = StereoSensor(env.scene.sub_scenes[0], cameras, env.stereo_config)

    def sense(self, env: Any, capture: CameraCapture, rng: np.random.Generator) -> CameraCapture:
        from nesy_maniskill.tasks.sensors.rgb_noise import noisy_rgb

        depth = env._stereo.depth(capture.camera, rng)  # its own depth, the colour camera's noise
        return replace(capture, rgb=noisy_rgb(capture.rgb, rng, env.noisy_config.rgb), depth=depth)
