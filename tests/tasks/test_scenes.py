"""Scene and goal sampling, without the simulator."""

import numpy as np
import pytest

from nesy_maniskill.symbolic import Relation
from nesy_maniskill.symbolic.predicates import ground_truth_state
from nesy_maniskill.tasks.objects import SPECS
from nesy_maniskill.tasks.scenes import (
    GRASP_MARGIN,
    LAYOUT_MARGIN,
    TALL_HEIGHT,
    TALL_MARGIN,
    GoalTemplate,
    check_num_objects,
    rect_corners,
    rects_overlap,
    sample_scene,
)
from nesy_maniskill.tasks.stacking import ClearStackEnv, DeepStackEnv, SimpleStackEnv

TEMPLATES = [SimpleStackEnv.DEFAULT_GOAL, DeepStackEnv.DEFAULT_GOAL, ClearStackEnv.DEFAULT_GOAL]


def layout_state(layout):
    """The symbolic state the layout describes, from its exact boxes (gap-based contacts)."""
    lo, hi = [], []
    for o in layout.objects:
        c, s = np.cos(o.yaw), np.sin(o.yaw)
        half = np.abs(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])) @ o.spec.half_size
        lo.append(np.asarray(o.position) - half)
        hi.append(np.asarray(o.position) + half)
    return ground_truth_state(layout.names, np.array(lo), np.array(hi))


CASES = [(t, n) for t in TEMPLATES for n in (3, 5, 7, 10) if len(GoalTemplate.parse(t).variables) <= n]


@pytest.mark.parametrize(("template", "n"), CASES)
def test_sampled_goals_are_feasible_and_not_already_true(template, n):
    tpl = GoalTemplate.parse(template)
    for seed in range(25):
        layout = sample_scene(np.random.default_rng(seed), n, tpl)
        assert len(layout.objects) == n
        specs = {o.name: o.spec for o in layout.objects}
        for atom in layout.goal:
            if atom.relation is Relation.ON:
                top, base = atom.args
                assert specs[top].graspable, f"{specs[top].model_id} cannot be picked"
                assert specs[top].fits_on(specs[base])
        # only pickable objects start on top of others, so every scene can be taken apart
        for o in layout.objects:
            if o.support is not None:
                assert o.spec.graspable and o.spec.fits_on(specs[o.support])
        state = layout_state(layout)
        assert not state.holds(layout.goal)
        for atom in layout.goal:
            assert atom not in state or atom.relation is not Relation.ON
        if Relation.CLEAR in {a.relation for a in layout.goal}:
            cleared = [a.args[0] for a in layout.goal if a.relation is Relation.CLEAR]
            assert all(any(o.support == c for o in layout.objects) for c in cleared)


def test_layout_has_no_overlapping_towers():
    for seed in range(20):
        layout = sample_scene(np.random.default_rng(seed), 10, GoalTemplate.parse(TEMPLATES[0]))
        bases = [o for o in layout.objects if o.support is None]
        rects = np.stack([rect_corners(o.position[0], o.position[1], o.spec.size[0], o.spec.size[1], o.yaw) for o in bases])
        overlap = rects_overlap(rects, rects)
        np.fill_diagonal(overlap, False)
        assert not overlap.any()


def test_sampling_is_deterministic_per_seed():
    tpl = GoalTemplate.parse(TEMPLATES[1])
    a = sample_scene(np.random.default_rng(7), (5, 9), tpl)
    b = sample_scene(np.random.default_rng(7), (5, 9), tpl)
    assert a == b


def test_rect_overlap_test():
    a = rect_corners(0, 0, 0.1, 0.1, 0.0)
    b = rect_corners(0.09, 0, 0.1, 0.1, np.pi / 4)
    c = rect_corners(0.2, 0, 0.1, 0.1, 0.0)
    assert rects_overlap(a, b)[0, 0]
    assert not rects_overlap(a, c)[0, 0]


def test_catalogue_feasibility_facts():
    assert not SPECS["003_cracker_box"].graspable  # lies flat: too wide for an 8 cm gripper
    assert SPECS["077_rubiks_cube"].graspable
    assert SPECS["077_rubiks_cube"].fits_on(SPECS["003_cracker_box"])
    assert not SPECS["003_cracker_box"].fits_on(SPECS["077_rubiks_cube"])


@pytest.mark.parametrize("bad", [2, 11, (2, 5), (5, 3), (4, 12), "x"])
def test_num_objects_errors_name_the_valid_range(bad):
    with pytest.raises(ValueError, match="3 <= low <= high <= 10|int or a"):
        check_num_objects(bad)


def test_goal_template_errors():
    with pytest.raises(ValueError, match="On and Clear only"):
        GoalTemplate.parse("LeftOf(A,B)")
    with pytest.raises(ValueError, match="no atoms"):
        GoalTemplate.parse(" ")


def test_towers_with_a_graspable_object_keep_room_for_the_hand():
    """On an uncrowded table a graspable tower's footprint grown by GRASP_MARGIN (a tall
    one's by TALL_MARGIN more) stays clear of every neighbour's grown by LAYOUT_MARGIN."""
    template = GoalTemplate.parse(TEMPLATES[0])
    for seed in range(30):
        layout = sample_scene(np.random.default_rng(seed), 5, template)
        bases = [o for o in layout.objects if o.support is None]

        def tower(base, layout=layout):
            members, top = [base], base
            while (top := next((o for o in layout.objects if o.support == top.name), None)) is not None:
                members.append(top)
            return members

        for a in bases:
            members = tower(a)
            if not any(o.spec.graspable for o in members):
                continue
            grow = GRASP_MARGIN
            if sum(o.spec.size[2] for o in members) >= TALL_HEIGHT:
                grow += TALL_MARGIN
            mine = rect_corners(a.position[0], a.position[1], a.spec.size[0] + 2 * grow, a.spec.size[1] + 2 * grow, a.yaw)
            for b in bases:
                if b is a:
                    continue
                w, d = b.spec.size[0] + 2 * LAYOUT_MARGIN, b.spec.size[1] + 2 * LAYOUT_MARGIN
                theirs = rect_corners(b.position[0], b.position[1], w, d, b.yaw)
                assert not rects_overlap(mine[None], theirs[None]).any(), (seed, a.name, b.name)
