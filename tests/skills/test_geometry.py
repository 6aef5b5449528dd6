"""Pure geometry of the skills: grasp and place choices, free spots, pushes, views, timing."""

import numpy as np
import pytest
import sapien

from nesy_maniskill.skills.geometry import (
    Box,
    box_corners_3d,
    closing_angle,
    free_table_spots,
    grasp_angles,
    grasp_tcp_height,
    half_view_angle,
    look_at_pose,
    place_offsets,
    place_yaws,
    push_aside,
    push_path,
    tilted_quat,
    top_down_quat,
    view_distance,
    viewpoints,
)
from nesy_maniskill.skills.motion import time_parameterize
from nesy_maniskill.symbolic.atoms import ObjectEstimate, wrap_angle
from nesy_maniskill.tasks.scenes import rects_overlap

REGION = ((-0.22, 0.15), (-0.30, 0.30))


def _rot(q):
    return sapien.Pose(q=q).to_transformation_matrix()[:3, :3]


def _same_axis(a: float, b: float) -> bool:
    """Two closing angles close along the same line (equal modulo pi)."""
    return abs(wrap_angle(2 * (a - b))) < 1e-6


def test_box_from_estimate_top_bottom_and_extent():
    est = ObjectEstimate("o0", (0.1, 0.2, 0.05), (0.04, 0.08, 0.10), yaw=np.pi / 2)
    box = Box.from_estimate(est)
    assert box.top == pytest.approx(0.10) and box.bottom == pytest.approx(0.0)
    # turned a quarter: its 8 cm side now runs along world x
    assert box.extent_along([1, 0]) == pytest.approx(0.04)
    assert box.extent_along([0, 1]) == pytest.approx(0.02)


def test_top_down_quat_points_down_and_closes_along_the_angle():
    for angle in (-2.0, 0.0, 0.7, 3.0):
        rot = _rot(top_down_quat(angle))
        np.testing.assert_allclose(rot[:, 2], [0, 0, -1], atol=1e-6)
        np.testing.assert_allclose(rot[:, 1], [np.cos(angle), np.sin(angle), 0], atol=1e-6)
        assert np.linalg.det(rot) == pytest.approx(1.0)
        assert closing_angle(sapien.Pose(q=top_down_quat(angle))) == pytest.approx(wrap_angle(angle), abs=1e-6)


def test_tilted_quat_keeps_the_closing_axis_and_tilts_the_approach():
    rot = _rot(tilted_quat(0.3, 0.4))
    np.testing.assert_allclose(rot[:, 1], [np.cos(0.3), np.sin(0.3), 0], atol=1e-6)
    assert np.arccos(-rot[2, 2]) == pytest.approx(0.4, abs=1e-5)


def test_grasp_closes_across_the_short_side_nearest_wrist_turn_first():
    box = Box((0, 0, 0.05), (0.05, 0.10, 0.10), yaw=0.3)  # short side along the object's x
    angles = grasp_angles(box, current=0.3, max_width=0.072)
    assert len(angles) == 2 and all(_same_axis(a, 0.3) for a in angles)
    assert angles[0] == pytest.approx(0.3)
    turned = grasp_angles(box, current=0.3 + np.pi, max_width=0.072)
    assert turned[0] == pytest.approx(wrap_angle(0.3 + np.pi))


def test_square_footprints_allow_either_side_and_too_wide_gives_nothing():
    square = Box((0, 0, 0.03), (0.06, 0.062, 0.06))
    assert len(grasp_angles(square, 0.0, 0.072)) == 4
    wide = Box((0, 0, 0.07), (0.10, 0.10, 0.14))
    assert grasp_angles(wide, 0.0, 0.072) == []


def test_grasp_height_near_top_for_tall_and_mid_height_for_flat():
    tall = Box((0, 0, 0.05), (0.06, 0.06, 0.10))
    assert grasp_tcp_height(tall, 0.01, 0.025) == pytest.approx(0.075)
    flat = Box((0, 0, 0.015), (0.06, 0.06, 0.03))
    z = grasp_tcp_height(flat, 0.01, 0.025)
    assert z == pytest.approx(0.015)
    very_flat = Box((0, 0, 0.2 + 0.008), (0.06, 0.06, 0.016))  # on a support at 0.2
    assert grasp_tcp_height(very_flat, 0.01, 0.025) - 0.01 >= 0.2 + 0.005 - 1e-9


def test_place_yaws_line_up_long_sides():
    held = (0.05, 0.09, 0.04)  # long along its y
    target = Box((0, 0, 0.02), (0.20, 0.12, 0.04), yaw=0.5)  # long along its x
    yaws = place_yaws(held, held_yaw=0.0, target=target)
    assert len(yaws) == 2
    for yaw in yaws:  # the held object's y axis (its long side) along the target's x axis
        held_long = np.array([-np.sin(yaw), np.cos(yaw)])
        assert abs(held_long @ [np.cos(0.5), np.sin(0.5)]) == pytest.approx(1.0)
    assert place_yaws(held, 0.7, None) == [0.7]
    assert len(place_yaws((0.06, 0.06, 0.06), 0.0, target)) == 4


def test_free_table_spots_avoid_others_and_prefer_the_given_point():
    others = [Box((0.0, 0.0, 0.05), (0.10, 0.10, 0.10)), Box((-0.1, 0.2, 0.05), (0.10, 0.10, 0.10))]
    box = Box((0, 0, 0.06), (0.06, 0.06, 0.12))
    spots = free_table_spots(box, others, REGION, prefer=(0.0, 0.0))
    assert spots
    cand = np.stack([box.moved((x, y, 0.06)).corners() for x, y in spots[:50]])
    assert not rects_overlap(cand, np.stack([o.corners() for o in others])).any()
    first = np.array(spots[0])
    assert np.linalg.norm(first) < 0.2  # near the preferred point, yet clear of the box there
    flat = Box((0, 0, 0.01), (0.06, 0.06, 0.02))  # lower than the others: kept farther from them
    assert np.linalg.norm(free_table_spots(flat, others, REGION, prefer=(0.0, 0.0))[0]) > np.linalg.norm(first) + 0.04
    crowded = [Box((x, y, 0.05), (0.1, 0.1, 0.1)) for x in np.arange(-0.25, 0.2, 0.09) for y in np.arange(-0.35, 0.35, 0.09)]
    assert free_table_spots(box, crowded, REGION, prefer=(0, 0)) == []


def test_free_table_spots_drop_the_tall_extra_before_giving_up():
    """A table where only spots beside tall objects are left still yields one."""
    region = ((0.0, 0.0), (-0.2, 0.2))  # one column of centres
    tall = [Box((0.0, -0.15, 0.1), (0.1, 0.1, 0.2)), Box((0.0, 0.15, 0.1), (0.1, 0.1, 0.2))]
    flat = Box((0, 0, 0.01), (0.06, 0.06, 0.02))
    spots = free_table_spots(flat, tall, region, prefer=(0.0, 0.0), tall_extra=0.2)
    assert spots and abs(spots[0][1]) < 0.05


def test_place_offsets_stay_on_a_long_target():
    target = Box((0.1, 0.0, 0.02), (0.18, 0.09, 0.04), yaw=np.pi / 2)  # long side along world y
    spots = place_offsets((0.06, 0.06, 0.06), target)
    assert np.allclose(spots[0], [0.1, 0.0])
    assert len(spots) == 3
    for xy in spots[1:]:
        assert abs(xy[0] - 0.1) < 1e-9 and 0.01 < abs(xy[1]) <= (0.18 - 0.06) / 2
    assert len(place_offsets((0.17, 0.06, 0.06), target)) == 1  # no room to slide


def test_push_path_starts_behind_the_object_and_moves_it_forward():
    box = Box((0.0, 0.0, 0.03), (0.06, 0.06, 0.06))
    path = push_path(box, [0, 1], 0.05, finger_half_thickness=0.011, tip_below_tcp=0.01, current_angle=0.0)
    assert path.start[1] < -0.03 - 0.011 and abs(path.start[0]) < 1e-9
    assert path.end[1] - path.start[1] == pytest.approx(0.02 + 0.05)
    assert 0.016 <= path.tcp_z <= 0.04
    for angle in path.closing_angles:  # the fingers close across the push direction
        assert abs(np.array([np.cos(angle), np.sin(angle)]) @ [0, 1]) < 1e-9
    with pytest.raises(ValueError, match="distance"):
        push_path(box, [0, 1], 0.0, 0.011, 0.01, 0.0)
    with pytest.raises(ValueError, match="horizontal"):
        push_path(box, [0, 0, 1], 0.05, 0.011, 0.01, 0.0)


def test_push_aside_is_perpendicular_to_the_ray_and_clears_it():
    camera = (0.4, 0.0)
    hidden = Box((-0.15, 0.0, 0.03), (0.06, 0.06, 0.06))
    obstacle = Box((0.0, 0.01, 0.05), (0.08, 0.08, 0.10))  # in front of it, a bit to the left
    direction, dist = push_aside(camera, hidden, obstacle, REGION)
    ray = np.array([-0.55, 0.0]) / 0.55
    assert abs(direction @ ray) < 1e-9
    assert direction[1] > 0  # to the side it already leans to
    moved = obstacle.xy + direction * dist
    normal = np.array([-ray[1], ray[0]])
    gap = abs(normal @ (moved - hidden.xy)) - hidden.extent_along(normal) - obstacle.extent_along(normal)
    assert gap >= 0.03 - 1e-9


def test_look_at_pose_looks_at_the_target():
    pose = look_at_pose([0.1, 0.2, 0.5], [0.1, 0.2, 0.0], [1.0, 0.0, 0.0])
    rot = pose.to_transformation_matrix()[:3, :3]
    np.testing.assert_allclose(rot[:, 0], [0, 0, -1], atol=1e-6)  # x forward, straight down
    np.testing.assert_allclose(rot[:, 2], [1, 0, 0], atol=1e-6)  # rolled as hinted
    with pytest.raises(ValueError, match="parallel"):
        look_at_pose([0, 0, 1], [0, 0, 0], [0, 0, 1])


WRIST_K = np.array([[112.0, 0.0, 112.0], [0.0, 112.0, 112.0], [0.0, 0.0, 1.0]])  # the wrist camera: 224 px, 90 deg
BASE_XY = np.array([-0.615, 0.0])  # where the Panda stands


def _pixels(eye, target, roll: float, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (N, 2) and depths (N,) of world ``points`` seen by a camera at ``eye`` looking at
    ``target`` with the given roll (SAPIEN's camera frame to OpenCV's: x right = -y, y down = -z)."""
    cam = look_at_pose(eye, target, [np.cos(roll), np.sin(roll), 0.0]).to_transformation_matrix()
    local = (points - cam[:3, 3]) @ cam[:3, :3]
    cv = np.stack([-local[:, 1], -local[:, 2], local[:, 0]], axis=1)
    uv = (cv @ WRIST_K.T)[:, :2] / cv[:, 2:3]
    return uv, cv[:, 2]


def test_half_view_angle_is_the_nearest_image_edge():
    assert half_view_angle(WRIST_K, 224, 224) == pytest.approx(np.pi / 4)
    off = WRIST_K.copy()
    off[0, 2] = 100.0  # principal point left of centre: the left edge is nearer
    assert half_view_angle(off, 224, 224) == pytest.approx(np.arctan(100.0 / 112.0))


def test_view_distance_is_the_nearest_that_keeps_every_point_in_the_cone():
    points = np.array([[0.05, 0.0, 0.0], [-0.02, 0.04, 0.03], [0.0, -0.06, -0.02]])
    axis = np.array([np.sin(0.6), 0.0, np.cos(0.6)])
    half = np.radians(35.0)
    for nearest in (0.0, 0.3):
        r = view_distance(points, np.zeros(3), axis, half, nearest)
        for dist, inside in ((r, True), (r - 1e-3, False)):
            rel = points - dist * axis
            depth = -(rel @ axis)
            off = np.linalg.norm(rel + depth[:, None] * axis, axis=1)
            ok = bool(np.all(off <= depth * np.tan(half) + 1e-9) and np.all(depth >= nearest - 1e-9))
            assert ok is inside, (nearest, dist)
    with pytest.raises(ValueError, match="half_angle"):
        view_distance(points, np.zeros(3), axis, np.pi / 2, 0.1)


def test_a_large_box_is_seen_whole_from_farther_and_obliquely_a_small_one_closer():
    """The first viewpoint looks from the box's corner on the robot's side, tilted, and
    every corner of the box grown by the margin lands inside the image at every roll."""
    half = half_view_angle(WRIST_K, 224, 224)
    large = Box((0.05, 0.10, 0.105), (0.21, 0.16, 0.21), yaw=0.4)  # a cracker box, standing
    small = Box((0.05, 0.10, 0.025), (0.05, 0.05, 0.05), yaw=0.4)
    views = {}
    for name, box in (("large", large), ("small", small)):
        toward = BASE_XY - box.xy
        views[name] = viewpoints(box, toward, half, nearest=0.16, tilts=(0.75, 0.5), margin=0.01, fill=0.8)
        first = views[name][0]
        assert first.tilt == pytest.approx(0.75) and first.target == box.center
        axis = np.subtract(first.eye, first.target)
        axis /= np.linalg.norm(axis)
        assert np.degrees(np.arccos(axis[2])) == pytest.approx(np.degrees(0.75))
        assert axis[:2] @ toward > 0  # from the robot's side
        # two side faces face the camera, equally foreshortened (it looks along a diagonal)
        normals = [np.array([np.cos(box.yaw + k * np.pi / 2), np.sin(box.yaw + k * np.pi / 2)]) for k in range(4)]
        facing = sorted((n @ axis[:2] for n in normals), reverse=True)
        assert facing[1] > 0.1 and facing[2] < 0
        corners = box_corners_3d(box, 0.01)
        for view in views[name]:
            for roll in np.linspace(-np.pi, np.pi, 8, endpoint=False):
                uv, depth = _pixels(view.eye, view.target, roll, corners)
                assert np.all(uv >= 0) and np.all(uv <= 224), (name, view, roll)
                assert depth.min() >= 0.16 - 1e-6  # float32 poses
        assert [v.tilt for v in views[name][-2:]] == [0.0, 0.0]  # straight down last, then higher
        assert views[name][-1].eye[2] > views[name][-2].eye[2]
    dist = {n: float(np.linalg.norm(np.subtract(v[0].eye, v[0].target))) for n, v in views.items()}
    assert dist["large"] > dist["small"] + 0.1
    # the small box is as close as the nearest distance allows (its cone has room to spare)
    small_depth = _pixels(views["small"][0].eye, views["small"][0].target, 0.0, box_corners_3d(small, 0.01))[1]
    assert small_depth.min() == pytest.approx(0.16, abs=1e-6)
    assert views == {n: viewpoints(b, BASE_XY - b.xy, half, 0.16, (0.75, 0.5), 0.01, 0.8)
                     for n, b in (("large", large), ("small", small))}  # deterministic


def test_viewpoints_add_the_straight_line_from_the_robot_unless_a_corner_lies_on_it():
    half = half_view_angle(WRIST_K, 224, 224)
    square = Box((0.0, 0.0, 0.03), (0.06, 0.06, 0.06))
    turned = square.moved(square.center, yaw=np.pi / 4)  # a corner points at the robot
    assert len(viewpoints(square, (-1.0, 0.0), half, 0.16, (0.75,))) == 4  # corner, straight, down, higher
    assert len(viewpoints(turned, (-1.0, 0.0), half, 0.16, (0.75,))) == 3


def test_time_parameterize_respects_the_speed_limit_and_ends_at_the_goal():
    path = np.array([[0.0, 0.0], [0.5, 0.1], [1.0, -0.3]])
    traj = time_parameterize(path, vel=1.0, acc=2.0, dt=0.05)
    np.testing.assert_allclose(traj[-1], path[-1])
    steps = np.abs(np.diff(np.vstack([path[:1], traj]), axis=0)).max(axis=1)
    assert steps.max() <= 1.0 * 0.05 + 1e-9
    assert len(traj) == pytest.approx((1.0 / 1.0 + 1.0 / 2.0) / 0.05, abs=1)
    short = time_parameterize(np.array([[0.0], [0.01]]), vel=1.0, acc=2.0, dt=0.05)
    np.testing.assert_allclose(short[-1], [0.01])
    np.testing.assert_allclose(time_parameterize(np.array([[0.2], [0.2]]), 1.0, 2.0, 0.05), [[0.2]])
