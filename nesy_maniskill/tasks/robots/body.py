"""The robot's own body as perception needs it: surface points posed by forward kinematics.

A real robot masks itself out of its depth images from its URDF and joint encoders.
:class:`RobotSurface` does the same here: it samples points on every link's collision
shapes once (area-weighted on the triangles, about ``spacing`` apart), and
:meth:`RobotSurface.body` poses them with Pinocchio's forward kinematics of the current
joint positions from the robot's base pose. Nothing of the scene is read.
"""

from __future__ import annotations

import numpy as np

from nesy_maniskill.tasks.capture import RobotBody
from nesy_maniskill.tasks.internals import link_collision_shapes

DEFAULT_SPACING = 0.008
"""Metres between neighbouring surface points: finer than the smallest link face seen
from the scene camera (the finger pads, ~2 cm), coarse enough for a few thousand points."""


def _shape_triangles(shape) -> np.ndarray:
    """(T, 3, 3) triangles of one collision shape in its link's frame."""
    local = shape.get_local_pose().to_transformation_matrix()
    if hasattr(shape, "get_triangles") and hasattr(shape, "get_vertices"):
        vertices = np.asarray(shape.get_vertices(), dtype=np.float64) * np.asarray(shape.get_scale())
        tri = vertices[np.asarray(shape.get_triangles())]
    elif hasattr(shape, "get_half_size"):  # box
        h = np.asarray(shape.get_half_size(), dtype=np.float64)
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h
        faces = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
        tri = np.array([corners[[a, b, c]] for a, b, c, d in faces] + [corners[[a, c, d]] for a, b, c, d in faces])
    else:  # capsules, spheres, cylinders: their bounding box is a safe over-mask
        return np.zeros((0, 3, 3))
    return tri @ local[:3, :3].T + local[:3, 3]


def sample_triangles(tri: np.ndarray, spacing: float, rng: np.random.Generator) -> np.ndarray:
    """Points on triangles, about ``spacing`` apart (area / spacing^2 per triangle, at least
    its three corners), so large faces are covered as densely as small ones."""
    if len(tri) == 0:
        return np.zeros((0, 3))
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    counts = np.ceil(area / spacing**2).astype(int)
    which = np.repeat(np.arange(len(tri)), counts)
    u, v = rng.random((2, len(which)))
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    t = tri[which]
    inside = t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])
    return np.vstack([inside, tri.reshape(-1, 3)])


class RobotSurface:
    """The collision surface of one ManiSkill articulation, in its links' frames."""

    def __init__(self, robot, spacing: float = DEFAULT_SPACING) -> None:
        self.spacing = float(spacing)
        self._robot = robot
        self._model = robot.create_pinocchio_model()
        rng = np.random.default_rng(0)  # the same points every time: the mask is deterministic
        self._links: list[tuple[int, np.ndarray]] = []
        for index, link in enumerate(robot.get_links()):
            tri = [_shape_triangles(s) for s in link_collision_shapes(link)]
            tri = [t for t in tri if len(t)]
            if tri:
                self._links.append((index, sample_triangles(np.concatenate(tri), self.spacing, rng)))

    def body(self) -> RobotBody:
        """The body at the robot's current joint positions (forward kinematics from the base)."""
        qpos = self._robot.get_qpos()[0].cpu().numpy().astype(np.float64)
        base = self._robot.pose.to_transformation_matrix()[0].cpu().numpy().astype(np.float64)
        self._model.compute_forward_kinematics(qpos)
        parts = []
        for index, local in self._links:
            pose = base @ self._model.get_link_pose(index).to_transformation_matrix()
            parts.append(local @ pose[:3, :3].T + pose[:3, 3])
        return RobotBody(qpos=qpos, points=np.concatenate(parts), spacing=self.spacing)
