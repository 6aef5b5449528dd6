"""The model-based pose fit (:mod:`nesy_maniskill.perception.rgbd.pose_fit`) on synthetic
depth: a box or a cylinder on a table, ray-cast from a camera (so its bottom and back
are hidden), optionally through the noisy sensor's depth model
(:func:`~nesy_maniskill.tasks.sensors.depth_noise.noisy_depth`). The fit starts from
what today's box estimate gives (the points' footprint centre, yaw and top), as the
``rgbd`` translator would. Primitive shapes only: the tests need no YCB models.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from nesy_maniskill.perception.geometry import backproject, oriented_footprint
from nesy_maniskill.perception.rgbd.cloud import build_cloud
from nesy_maniskill.perception.rgbd.pose_fit import (
    DepthView,
    PoseFitConfig,
    fit_pose,
    fit_segment,
)
from nesy_maniskill.perception.rgbd.shapes import model_shape
from nesy_maniskill.perception.rgbd.translator import RGBDConfig, observe
from nesy_maniskill.perception.sensing import SensorFrame
from nesy_maniskill.symbolic.atoms import wrap_angle
from nesy_maniskill.tasks.capture import RobotBody
from nesy_maniskill.tasks.objects import SPECS
from nesy_maniskill.tasks.sensors.depth_noise import DepthNoiseConfig, axial_sigma, noisy_depth

SIZE = 224
FX = SIZE / 2 / np.tan(np.deg2rad(55) / 2)
K = np.array([[FX, 0, SIZE / 2], [0, FX, SIZE / 2], [0, 0, 1.0]])
BOX, CAN, BIG = "008_pudding_box", "005_tomato_soup_can", "003_cracker_box"
CONFIG = PoseFitConfig(shape_source="primitive")
SUPPORT_STD = 0.001


def look_at(eye, target) -> np.ndarray:
    """OpenCV cam2world of a camera at ``eye`` looking at ``target`` (x right, y down)."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    fwd = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right = right / np.linalg.norm(right) if np.linalg.norm(right) > 1e-6 else np.array([1.0, 0.0, 0.0])
    t = np.eye(4)
    t[:3, :3] = np.column_stack([right, np.cross(fwd, right), fwd])
    t[:3, 3] = eye
    return t


def _hit_box(o, d, half):
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (-half - o) / d, (half - o) / d
    near = np.nanmax(np.minimum(t1, t2), axis=1)
    far = np.nanmin(np.maximum(t1, t2), axis=1)
    return np.where((near <= far) & (near > 0), near, np.inf)


def _hit_cylinder(o, d, half):
    r = max(half[0], half[1])
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = 2 * (o[0] * d[:, 0] + o[1] * d[:, 1])
    disc = b * b - 4 * a * (o[0] ** 2 + o[1] ** 2 - r * r)
    with np.errstate(divide="ignore", invalid="ignore"):
        ts = (-b - np.sqrt(np.maximum(disc, 0.0))) / (2 * a)
        side = (disc >= 0) & (ts > 0) & (np.abs(o[2] + ts * d[:, 2]) <= half[2])
        tc = (np.sign(o[2]) * half[2] - o[2]) / d[:, 2]
    cap = (tc > 0) & (((o[:2] + tc[:, None] * d[:, :2]) ** 2).sum(axis=1) <= r * r)
    return np.minimum(np.where(side, ts, np.inf), np.where(cap, tc, np.inf))


def render(objects, cam2world):
    """z-depth (H, W) and owner (0 table, k + 1 object k) of upright ``objects``, each
    (model id, centre, yaw), on the table z = 0."""
    v, u = np.mgrid[0:SIZE, 0:SIZE]
    ray = np.stack([(u + 0.5 - K[0, 2]) / FX, (v + 0.5 - K[1, 2]) / FX, np.ones(u.shape)], -1).reshape(-1, 3)
    d, o = ray @ cam2world[:3, :3].T, cam2world[:3, 3]  # t along d is the z-depth
    with np.errstate(divide="ignore"):
        best = np.where(-o[2] / d[:, 2] > 0, -o[2] / d[:, 2], np.inf)
    owner = np.zeros(len(d), dtype=int)
    for k, (model, centre, yaw) in enumerate(objects):
        spec = SPECS[model]
        c, s = np.cos(yaw), np.sin(yaw)
        rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
        hit = (_hit_box if spec.shape == "box" else _hit_cylinder)((o - centre) @ rot, d @ rot, spec.half_size)
        closer = hit < best
        best[closer], owner[closer] = hit[closer], k + 1
    depth = np.where(np.isfinite(best), best, 0.0).reshape(SIZE, SIZE).astype(np.float32)
    return depth, owner.reshape(SIZE, SIZE)


def on_table(model, x, y, yaw=0.0):
    return model, np.array([x, y, SPECS[model].size[2] / 2]), yaw


def fit_scene(objects, eye, rng=None, target=(0.0, 0.0, 0.03), config=CONFIG, support_error=0.0):
    """Render (with the noisy sensor's depth when ``rng`` is given), take object 0's
    points and fit its model from a box-estimate start (its support measured
    ``support_error`` too high)."""
    cam = look_at(eye, target)
    depth, owner = render(objects, cam)
    if rng is not None:
        rgb = np.full((SIZE, SIZE, 3), 128, np.uint8)
        depth = noisy_depth(depth, rgb, K, rng, DepthNoiseConfig())
    pts = backproject(depth, K, cam)
    seg = (owner == 1) & (depth > 0) & (pts[..., 2] > 0.005)
    points = pts[seg]
    centre, _, yaw = oriented_footprint(points[:, :2])
    rng_m = float(np.median(depth[seg]))
    # the table's height as measured, to SUPPORT_STD (noise-free views: exactly)
    support = support_error + (0.0 if rng is None else float(rng.normal(0.0, SUPPORT_STD)))
    return fit_pose(
        points, model_shape(SPECS[objects[0][0]], "primitive"), DepthView(depth, K, cam),
        centre_xy=centre, yaw=yaw, support_z=support, top_z=float(np.percentile(points[:, 2], 98)),
        depth_sigma=float(axial_sigma(rng_m, DepthNoiseConfig())), pixel_size=rng_m / FX,
        support_std=SUPPORT_STD, config=config,
    )


EYE = (0.12, -0.55, 0.5)


@pytest.mark.parametrize("model", [BOX, CAN, BIG])
def test_a_noise_free_view_gives_the_pose_to_a_millimetre(model):
    truth = on_table(model, 0.03, -0.02, 0.5)
    fit = fit_scene([truth], EYE)
    assert np.linalg.norm(np.array(fit.position) - truth[1]) < 1e-3
    assert abs(fit.position[2] - truth[1][2]) < 5e-4  # the hidden bottom comes from the model
    if SPECS[model].shape == "box":
        assert abs(np.degrees(wrap_angle(fit.yaw - 0.5, np.pi))) < 1.0
    else:
        assert fit.yaw == 0.0 and fit.covariance[3, 3] == pytest.approx(np.pi**2 / 3)
    assert fit.size == SPECS[model].size and fit.inlier_share > 0.95 and fit.converged


@pytest.mark.parametrize("model", [BOX, CAN])
def test_a_noisy_partial_view_gives_the_pose_within_a_few_millimetres(model):
    rng = np.random.default_rng(3)
    for k in range(5):
        truth = on_table(model, 0.02 * k - 0.04, 0.01, 0.3 + 0.5 * k)
        blocker = on_table(BOX, truth[1][0] + 0.06, truth[1][1] - 0.09, 0.2)  # hides its front-right
        fit = fit_scene([truth, blocker], EYE, rng)
        assert np.linalg.norm(np.array(fit.position) - truth[1]) < 5e-3, k


def test_a_box_turned_by_half_a_turn_is_the_same_estimate():
    a = fit_scene([on_table(BOX, 0.0, 0.0, 0.4)], EYE)
    b = fit_scene([on_table(BOX, 0.0, 0.0, 0.4 + np.pi)], EYE)
    np.testing.assert_allclose(a.position, b.position, atol=1e-6)
    assert wrap_angle(a.yaw - b.yaw, np.pi) == pytest.approx(0.0, abs=1e-6)
    assert -np.pi / 2 <= a.yaw < np.pi / 2


def test_the_95_percent_region_holds_the_true_position_about_95_percent_of_the_time():
    rng = np.random.default_rng(7)
    inside = []
    for _ in range(200):
        truth = on_table(BOX, *rng.uniform(-0.1, 0.1, 2), rng.uniform(-np.pi, np.pi))
        eye = (rng.uniform(-0.3, 0.3), rng.uniform(-0.7, -0.4), rng.uniform(0.35, 0.6))
        fit = fit_scene([truth], eye, rng)
        e = np.array(fit.position) - truth[1]
        inside.append(e @ np.linalg.solve(fit.position_covariance, e) <= chi2.ppf(0.95, 3))
    assert 0.90 <= np.mean(inside) <= 0.98


@pytest.mark.parametrize("support_error", [0.0, -0.03])
def test_one_flat_face_seen_from_above_pins_height_not_position(support_error):
    """Straight down on a large box only its top face is seen: the height is known (from
    the support it rests on, or, where the measured support is wrong, from the face), the
    position along the face is not."""
    truth = on_table(BIG, 0.0, 0.0, 0.3)
    fit = fit_scene([truth], (0.0, 0.0, 0.5), target=(0.0, 0.0, 0.0), support_error=support_error)
    var = np.diag(fit.covariance)
    assert min(var[0], var[1]) > 100 * var[2]
    assert abs(fit.position[2] - truth[1][2]) < 1e-3


def test_fit_segment_fits_an_rgbd_segment():
    """The wiring into ``rgbd``'s own cloud and segments (what the translator will call)."""
    truth = on_table(BOX, 0.02, 0.03, 0.7)
    cam = look_at(EYE, (0.0, 0.0, 0.03))
    depth, owner = render([truth], cam)
    rgb = np.where(owner[..., None] == 1, np.uint8(200), np.uint8(120)).astype(np.uint8).repeat(3, axis=2)
    frame = SensorFrame(
        rgb=rgb, depth=depth, intrinsics=K, cam2world=cam, object_names=("o0",),
        catalogue=(SPECS[BOX],), robot=RobotBody(np.zeros(9), np.array([[3.0, 3.0, 3.0]]), 0.008),
    )
    obs = observe(frame, RGBDConfig())
    assert len(obs.segments) == 1
    fit = fit_segment(obs.segments[0], build_cloud(frame), frame, SPECS[BOX], CONFIG)
    assert np.linalg.norm(np.array(fit.position) - truth[1]) < 2e-3


def test_too_few_points_give_no_fit():
    view = DepthView(np.zeros((4, 4), np.float32), K, np.eye(4))
    fit = fit_pose(np.zeros((3, 3)), model_shape(SPECS[BOX], "primitive"), view, centre_xy=np.zeros(2),
                   yaw=0.0, support_z=0.0, top_z=0.04, depth_sigma=0.001, pixel_size=0.003, config=CONFIG)
    assert fit is None


@pytest.mark.parametrize("source", ["primitive", pytest.param("ycb", marks=pytest.mark.ycb)])
def test_model_surfaces_span_the_catalogue_size_in_the_rest_frame(source):
    from nesy_maniskill.tasks.objects import CATALOGUE

    for spec in CATALOGUE:
        shape = model_shape(spec, source)
        lo, hi = shape.points.min(axis=0), shape.points.max(axis=0)
        np.testing.assert_allclose(hi - lo, spec.size, atol=0.003)
        np.testing.assert_allclose((hi + lo) / 2, 0.0, atol=0.002)
        outward = np.einsum("ij,ij->i", shape.normals, shape.points) > 0
        assert outward.mean() > 0.9 and shape.yaw_period == (np.pi if spec.shape == "box" else 0.0)


def test_small_gicps_hessian_is_carried_to_the_pose_parameters():
    """small_gicp's H is over a perturbation of the segment's points; carried to the
    model's (x, y, z, yaw) it must be the point-to-plane Gauss-Newton Hessian of those."""
    import small_gicp
    from scipy.spatial import cKDTree

    from nesy_maniskill.perception.rgbd.pose_fit import _pose, _rigid_inverse, _to_pose_params

    shape = model_shape(SPECS[BOX], "primitive", 0.003)
    pose = _pose(np.array([0.3, -0.2, 0.05]), 0.4)
    source = shape.points[shape.points[:, 2] > -0.01][::3] @ pose[:3, :3].T + pose[:3, 3]
    target = small_gicp.PointCloud(shape.points)
    tree = small_gicp.KdTree(target)
    small_gicp.estimate_normals(target, tree, 10)
    result = small_gicp.align(target, small_gicp.PointCloud(source), tree, init_T_target_source=_rigid_inverse(pose),
                              registration_type="PLANE_ICP", max_correspondence_distance=0.01, max_iterations=1)
    h4 = _to_pose_params(np.asarray(result.H), pose[:3, 3])
    world = shape.points @ pose[:3, :3].T + pose[:3, 3]
    _, nn = cKDTree(world).query(source)
    n = shape.normals[nn] @ pose[:3, :3].T
    jac = np.column_stack([n, np.einsum("ij,ij->i", n, np.cross([0.0, 0.0, 1.0], world[nn] - pose[:3, 3]))])
    np.testing.assert_allclose(h4, jac.T @ jac, rtol=0.1, atol=0.02 * np.abs(jac.T @ jac).max())


def test_auto_shape_follows_the_catalogue_looks():
    """Stand-ins are fitted as the boxes and cylinders the env built, even where the YCB
    meshes are installed: the catalogue entry, not the disk, says what the object is."""
    from dataclasses import replace

    spec = replace(SPECS["005_tomato_soup_can"], looks="primitive")
    assert model_shape(spec, "auto").source == "primitive"
