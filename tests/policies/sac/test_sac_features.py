"""The SAC observation and action table: slots, flattening, masks, the table's actions."""

import numpy as np
import pytest

from nesy_maniskill.policies.sac import features as F
from nesy_maniskill.symbolic.actions import TABLE, ActionKind, SymbolicAction
from nesy_maniskill.symbolic.atoms import (
    Clear,
    CloseTo,
    ObjectEstimate,
    On,
    ProbabilisticSymbolicState,
    SymbolicState,
)

OBJECTS = ("mug", "box", "can", "ball")
GOAL = (On("can", "box"), Clear("ball"))


def _belief(atoms, vis=None):
    est = {o: ObjectEstimate(o, (0, 0, 0), (0.05, 0.05, 0.05), visibility=(vis or {}).get(o, 1.0)) for o in OBJECTS}
    return ProbabilisticSymbolicState.from_state(SymbolicState.from_atoms(OBJECTS, atoms), 0.95, 0.02, est)


def test_slots_put_the_goal_objects_first_in_goal_order():
    assert F.slot_order(OBJECTS, GOAL) == ("can", "box", "ball", "mug")
    with pytest.raises(ValueError, match="at most 10 objects"):
        F.slot_order(tuple(f"o{i}" for i in range(11)), ())
    with pytest.raises(ValueError, match="names 'cup'"):
        F.slot_order(OBJECTS, (On("cup", "box"),))


def test_flatten_reorders_pads_and_has_the_documented_size():
    slots = F.slot_order(OBJECTS, GOAL)
    b = F.BeliefArrays.of(_belief([On("mug", "can")], {"ball": 0.3}), slots)
    assert b.pairs.shape == (1, 4, F.N, F.N) and b.present.sum() == 4
    assert b.pairs[0, 0, 3, 0] == pytest.approx(0.95)  # On(mug, can): mug is slot 3, can slot 0
    assert b.pairs[0, 0, 0, 3] == pytest.approx(0.02) and b.pairs[0, :, 4:].max() == 0
    assert b.visibility[0, 2] == pytest.approx(0.3) and b.visibility[0, 4:].max() == 0
    g = F.Goal.of(slots, GOAL)
    assert g.below.tolist()[:4] == [1, -3, -3, -3] and g.clear.tolist()[:4] == [False, False, True, False]
    obs = F.flatten(b, g.below[None], g.clear[None], np.array([2]))
    assert obs.shape == (1, F.FEATURE_SIZE) and obs.dtype == np.float32
    hand = obs[0, -(F.N + 1):]
    assert hand[2] == 1 and hand.sum() == 1
    empty = F.flatten(b, g.below[None], g.clear[None], np.array([F.EMPTY]))[0, -(F.N + 1):]
    assert empty[-1] == 1 and empty.sum() == 1


def test_every_table_entry_maps_to_one_project_action():
    slots = tuple(f"o{i}" for i in range(F.N))
    seen = set()
    for k in range(F.NUM_ACTIONS):
        a = F.to_symbolic(k, slots, "o3")
        assert (a is None) == (k == F.STOP)
        seen.add(a)
    assert len(seen) == F.NUM_ACTIONS
    assert F.to_symbolic(F.PLACE0, slots, "o3") == SymbolicAction(ActionKind.PLACE, ("o3", TABLE))
    assert F.to_symbolic(int(F.push_index(4, 7)), slots, None) == SymbolicAction(
        ActionKind.PUSH_OBSTACLE, ("o4", "o7"))
    with pytest.raises(ValueError, match="outside the table"):
        F.to_symbolic(F.NUM_ACTIONS, slots, None)


def test_masks_follow_the_hand_and_the_push_conditions():
    slots = F.slot_order(OBJECTS, GOAL)
    # ball (slot 2, a goal object) is occluded; mug (slot 3) is a free non-goal block close to it
    b = F.BeliefArrays.of(_belief([On("can", "box"), CloseTo("ball", "mug"), CloseTo("mug", "ball")],
                                  {"ball": 0.2}), slots)
    objs = np.zeros((1, F.N), dtype=bool)
    objs[0, :3] = True
    empty = F.valid_actions(b, objs, np.array([F.EMPTY]))[0]
    assert empty[F.PICK0:F.PICK0 + 4].all() and not empty[F.PICK0 + 4:F.PLACE0].any()
    assert not empty[F.PLACE0:F.LOOK0].any() and empty[F.STOP]
    pushes = np.nonzero(empty[F.PUSH0:F.STOP])[0] + F.PUSH0
    assert pushes.tolist() == [F.push_index(3, 2)]  # push mug away from the hidden ball, nothing else
    held = F.valid_actions(b, objs, np.array([1]))[0]
    assert held[F.PLACE0] and held[F.PLACE0 + 1 + np.array([0, 2, 3])].all() and not held[F.PLACE0 + 2]
    assert not held[F.PICK0:F.PLACE0].any() and not held[F.LOOK0:].any()  # nor stop: the hand must empty


def test_believed_goal_needs_every_goal_atom_and_an_empty_hand():
    slots = F.slot_order(OBJECTS, GOAL)
    g = F.Goal.of(slots, GOAL)
    done = F.BeliefArrays.of(_belief([On("can", "box"), Clear("ball")]), slots)
    half = F.BeliefArrays.of(_belief([On("can", "box")]), slots)
    args = (g.below[None], g.clear[None])
    assert F.believed_goal(done, *args, np.array([F.EMPTY]), 0.9)[0]
    assert not F.believed_goal(done, *args, np.array([3]), 0.9)[0]
    assert not F.believed_goal(half, *args, np.array([F.EMPTY]), 0.9)[0]
    assert not F.believed_goal(done, *args, np.array([F.EMPTY]), 0.96)[0]



def test_a_perceived_belief_flattens_as_the_training_world_does():
    """One model-env scene rebuilt as a ProbabilisticSymbolicState (what the runner hands the
    policy, objects in another order) gives the very observation and mask the network trained on."""
    from nesy_maniskill.policies.sac.model_env import ModelEnv
    from nesy_maniskill.symbolic.atoms import GroundAtom, Relation

    for seed in range(4):
        env = ModelEnv(1, seed=seed)
        obs, mask, b = env.observe()
        n = int(b.present.sum())
        names = [f"s{i}" for i in range(n)]
        template = env._templates[env.family[0]]
        var = {v: names[i] for i, v in enumerate(template.variables)}
        goal = [GroundAtom(a.relation, tuple(var[x] for x in a.args)) for a in template.atoms]
        k = len(var)
        order = list(np.random.default_rng(seed).permutation(k)) + list(range(k, n))  # goal objects shuffled
        idx = np.array(order)
        probs = {rel: np.asarray(b.pairs[0, r, :n, :n], dtype=np.float64)[np.ix_(idx, idx)]
                 for r, rel in enumerate(F.PAIR_RELATIONS)}
        probs[Relation.CLEAR] = np.asarray(b.clear[0, :n], dtype=np.float64)[idx]
        est = {names[i]: ObjectEstimate(names[i], (0, 0, 0), (0.05,) * 3, visibility=float(b.visibility[0, i]))
               for i in range(n)}
        belief = ProbabilisticSymbolicState(tuple(names[i] for i in order), probs, est)
        slots = F.slot_order(belief.objects, goal)
        assert slots == tuple(names)
        g = F.Goal.of(slots, goal)
        mine = F.BeliefArrays.of(belief, slots)
        held = np.array([F.EMPTY])
        assert np.allclose(F.flatten(mine, g.below[None], g.clear[None], held), obs, atol=1e-6)
        assert np.array_equal(F.valid_actions(mine, F.goal_objects(g.below[None], g.clear[None]), held), mask)
