"""Shared envs and hand-built scenes for the perception tests.

Building an env and its renderer's first capture (shader compilation on the CPU
renderer) take ~30 s each, so the tests share two envs for the whole session: a
primitive-object env with ``obs_mode="none"`` and a YCB env with
``obs_mode="rgb+depth+segmentation"``.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pytest
import torch
from mani_skill.utils.structs.pose import Pose

import nesy_maniskill  # noqa: F401  (registers the envs)
from nesy_maniskill.tasks.base import FLOOR_Z


@pytest.fixture(scope="session")
def primitive_env():
    env = gym.make(
        "NeSySimpleStack-v1", obs_mode="none", object_set="primitive", num_objects=(3, 10)
    )
    env.reset(seed=0)
    yield env
    env.close()


@pytest.fixture(scope="session")
def ycb_rgbd_env():
    """Only for tests marked ``@pytest.mark.ycb`` (skipped without the models)."""
    env = gym.make(
        "NeSySimpleStack-v1", obs_mode="rgb+depth+segmentation", object_set="ycb", num_objects=3
    )
    env.reset(seed=0)
    yield env
    env.close()


@dataclass(frozen=True)
class StackScene:
    """Who is where in a scene built by :func:`build_stack_scene`."""

    top: str
    base: str
    far: str
    parked: tuple[str, ...]  # moved off the table, out of every camera's view


def _place(env, name: str, xyz, yaw: float = 0.0) -> None:
    actor = env.unwrapped.objects[name]
    q = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
    actor.set_pose(
        Pose.create_from_pq(
            p=torch.tensor([xyz], dtype=torch.float32), q=torch.tensor([q], dtype=torch.float32)
        )
    )
    actor.set_linear_velocity(torch.zeros(1, 3))
    actor.set_angular_velocity(torch.zeros(1, 3))


def build_stack_scene(env, seed: int, far_xy=(0.05, -0.25), steps: int = 30) -> StackScene:
    """Reset, then put a smaller object on a larger one at (0.05, 0.1), a third object at
    ``far_xy`` and every other object on the floor behind the scene camera; settle."""
    env.reset(seed=seed)
    base_env = env.unwrapped
    specs = base_env.object_specs
    names = list(base_env.object_names)
    pairs = [(t, b) for t in names for b in names if t != b and specs[t].fits_on(specs[b])]
    top, base = max(pairs, key=lambda tb: np.prod(specs[tb[1]].size[:2]))
    far = next(n for n in names if n not in (top, base))
    parked = tuple(n for n in names if n not in (top, base, far))
    h_base, h_top = specs[base].size[2], specs[top].size[2]
    _place(env, base, (0.05, 0.10, h_base / 2 + 0.001), yaw=0.3)
    _place(env, top, (0.05, 0.10, h_base + h_top / 2 + 0.003), yaw=0.5)
    _place(env, far, (*far_xy, specs[far].size[2] / 2 + 0.001), yaw=-0.2)
    for i, name in enumerate(parked):
        _place(env, name, (4.0, 0.4 * i - 2.0, FLOOR_Z + specs[name].size[2] / 2 + 0.002))
    for _ in range(steps):
        base_env.scene.step()
    return StackScene(top, base, far, parked)


@pytest.fixture(scope="session")
def stack_scene_builder():
    return build_stack_scene


@pytest.fixture(scope="session")
def baseline_data(tmp_path_factory):
    """A tiny ``generate-data`` set (8 YCB scenes through the noisy sensor with domain
    randomization) and all of it through the ``rgbd`` detector, for the baselines' tests."""
    from nesy_maniskill.perception.baselines.data import detector_arrays
    from nesy_maniskill.perception.learned.dataset import GenerationConfig, generate
    from nesy_maniskill.perception.learned.reading import SceneDataset
    from nesy_maniskill.perception.rgbd.translator import RGBDTranslator

    out = tmp_path_factory.mktemp("baseline_data")
    config = GenerationConfig(scenes=8, shard_size=8, seed=3, val_fraction=0.25, test_fraction=0.25,
                              sensor="noisy", domain_randomization=True)
    generate(config, out, progress=False)
    dataset = SceneDataset(out)
    return out, detector_arrays(dataset, range(len(dataset)), RGBDTranslator())


def fitted_baseline(kind: str, arrays, seed: int = 0):
    """A fresh ``ltn`` or ``predinet`` network with its input standardisation fitted on
    ``arrays`` (a ``baseline_data`` set's detector arrays), as training starts."""
    import torch

    from nesy_maniskill.perception.baselines.checkpoint import build_model

    torch.manual_seed(seed)
    model = build_model(kind)
    model.norm.fit(torch.as_tensor(arrays.features), torch.as_tensor(arrays.seen))
    return model


@pytest.fixture(scope="session")
def baseline_model():
    """:func:`fitted_baseline`, for the baselines' tests."""
    return fitted_baseline
