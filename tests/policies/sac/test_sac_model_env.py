"""The vectorised model environment: problems, dynamics, rewards and the belief simulator."""

import numpy as np
import pytest

from nesy_maniskill.policies.pomdp.stacking_world import StackingModelConfig
from nesy_maniskill.policies.sac import features as F
from nesy_maniskill.policies.sac.model_env import (
    FAMILIES,
    HELD,
    RGBD_NOISY_CONFUSION,
    TABLE_ID,
    ModelEnv,
    ModelEnvConfig,
)
from nesy_maniskill.symbolic.atoms import Relation

CERTAIN = StackingModelConfig(pick_fail=0.0, place_fail=0.0, push_fail=0.0)


def _on_errors(env, rows=None):
    """(false-negative rate, false-positive rate) of On at 0.5 over visible present pairs."""
    b = env.belief()
    on = b.pairs[:, 0] if rows is None else b.pairs[:, 0][rows]
    below = env.below if rows is None else env.below[rows]
    truth = below[:, :, None] == np.arange(F.N)
    vis = (env.vis >= F.OCCLUDED_BELOW) & env.present
    vis = vis if rows is None else vis[rows]
    ok = vis[:, :, None] & vis[:, None, :] & ~np.eye(F.N, dtype=bool)
    return float(np.mean(on[truth & ok] <= 0.5)), float(np.mean(on[~truth & ok] > 0.5))


def test_problems_follow_the_task_families():
    env = ModelEnv(400, ModelEnvConfig(crowded_prob=0.0), seed=1)
    assert not env.goal_true().any()
    for k, fam in enumerate(env.cfg.families):
        rows = env.family == k
        assert rows.any(), fam
        n = env.present[rows].sum(axis=1)
        lo, hi = FAMILIES[fam][1]
        assert n.min() >= lo and n.max() <= hi
    clear = env.family == env.cfg.families.index("clear_stack")
    covered = (env.below[clear] == 0).any(axis=1)  # slot 0 is Clear(A)'s object
    assert covered.all()
    assert ((env.below >= -1) | ~env.present).all()  # nothing held at reset


def test_simulated_perception_has_the_measured_confusion_and_closer_looks_sharpen_it():
    env = ModelEnv(3000, ModelEnvConfig(occlusion_prob=0.0, model=CERTAIN), seed=2)
    fp_on, fn_on = RGBD_NOISY_CONFUSION[Relation.ON]
    fn, fp = _on_errors(env)
    assert fn == pytest.approx(fn_on, abs=0.012) and fp < 10 * fp_on + 1e-4
    b = env.belief()
    clear_t = ~(env.below[:, :, None] == np.arange(F.N)).any(axis=1)
    free = env.present & clear_t
    assert np.mean(b.clear[~clear_t & env.present] > 0.5) == pytest.approx(RGBD_NOISY_CONFUSION[Relation.CLEAR][0], abs=0.015)
    assert np.mean(b.clear[free] <= 0.5) < 0.02
    # a closer look at every slot 0: its atoms' confusion drops by closer_factor
    before = env.belief().pairs[:, 0].copy()
    env.step(np.full(env.B, F.LOOK0))
    after = env.belief().pairs[:, 0]
    untouched = np.ix_(range(env.B), range(1, F.N), range(1, F.N))
    assert np.array_equal(before[untouched], after[untouched])  # the same view, the same errors
    truth = env.below[:, :, None] == np.arange(F.N)
    row0 = np.zeros_like(truth)
    row0[:, 0, :] = row0[:, :, 0] = True
    row0 &= env.present[:, :, None] & env.present[:, None, :] & ~np.eye(F.N, dtype=bool)
    fn_closer = float(np.mean(after[truth & row0] <= 0.5))
    assert fn_closer < 0.5 * fn_on and fn_closer == pytest.approx(fn_on * 0.3, abs=0.015)


def _scene(below, goal_below, goal_clear=(), occluder=None):
    env = ModelEnv(1, ModelEnvConfig(families=("simple_stack",), occlusion_prob=0.0, model=CERTAIN), seed=3)
    n = len(below)
    env.present[0] = np.arange(F.N) < n
    env.below[0] = TABLE_ID
    env.below[0, :n] = below
    env.goal_below[0] = -3
    env.goal_below[0, :len(goal_below)] = goal_below
    env.goal_clear[0] = False
    env.goal_clear[0, list(goal_clear)] = True
    env.pos[0] = np.array([[0.0, 0.4 * i - 0.3] for i in range(F.N)]) / 2  # 0.2 m apart: not close
    env.vis[0] = env.present[0].astype(float)
    env.occluder[0] = -1
    for i, o in (occluder or {}).items():
        env.vis[0, i], env.occluder[0, i] = 0.2, o
        env.pos[0, o] = env.pos[0, i] + [0.08, 0.0]
    return env


def test_dynamics_and_rewards_are_the_pomdps():
    m = CERTAIN
    env = _scene([TABLE_ID, TABLE_ID, 1], [1, 2])  # goal On(0, 1), On(1, 2); 2 stands on 1
    st = env.step(np.array([F.PICK0 + 1]))  # 1 is covered: fails
    assert st.reward[0] == -m.step_cost - m.failure_penalty and env.below[0, 1] == TABLE_ID
    env.step(np.array([F.PICK0 + 2]))
    assert env.held[0] == 2
    st = env.step(np.array([F.PLACE0 + 1 + 1]))  # place 2 on 1 again
    assert st.reward[0] == -m.step_cost and env.below[0, 2] == 1
    for a in (F.PICK0 + 2, F.PLACE0, F.PICK0 + 1, F.PLACE0 + 1 + 2, F.PICK0 + 0):
        st = env.step(np.array([a]))
        assert not st.terminated[0]
    st = env.step(np.array([F.PLACE0 + 1 + 1]))  # On(0, 1) and On(1, 2): the belief says done
    assert st.terminated[0] and st.success[0] and st.reward[0] == m.goal_reward - m.step_cost
    env.reset_ended(st.terminated)
    assert env.t[0] == 0 and not env.goal_true()[0]


def test_stopping_short_of_the_goal_is_a_failure_and_the_horizon_truncates():
    env = _scene([TABLE_ID] * 3, [1, 2])
    st = env.step(np.array([F.STOP]))
    assert st.terminated[0] and not st.success[0] and st.reward[0] == -CERTAIN.step_cost - CERTAIN.failure_penalty
    env = _scene([TABLE_ID] * 3, [1, 2])
    for _ in range(env.cfg.horizon - 1):
        assert not env.step(np.array([F.LOOK0])).truncated[0]
    st = env.step(np.array([F.LOOK0]))
    assert st.truncated[0] and not st.terminated[0]


def test_occluded_objects_read_half_until_their_obstacle_is_pushed():
    env = _scene([TABLE_ID] * 4, [1, 2], occluder={0: 3})
    b = env.belief()
    assert np.allclose(b.pairs[0, [0, 3], 0, 1:4], 0.5) and b.clear[0, 0] == 0.5
    assert b.pairs[0, 2, 0, 3] > 0.5 and b.pairs[0, 2, 0, 1] < 0.5  # where it stands is seen
    _, mask, _ = env.observe()
    assert mask[0, F.push_index(3, 0)] and mask[0].sum() > 0
    env.step(np.array([F.LOOK0]))  # the camera cannot see through the obstacle
    assert np.allclose(env.belief().pairs[0, 0, 0, 1:4], 0.5)
    st = env.step(np.array([F.push_index(3, 0)]))
    assert st.reward[0] == -CERTAIN.step_cost and env.vis[0, 0] == 1.0 and env.sharp[0, 0]
    assert env.belief().pairs[0, 0, 0, 1:4].max() < 0.5  # 0 stands on the table, now seen
    env = _scene([TABLE_ID, TABLE_ID, TABLE_ID, 2], [1, 2])  # 3 stands on 2: not a free block
    st = env.step(np.array([F.push_index(3, 0)]))
    assert st.reward[0] == -CERTAIN.step_cost - CERTAIN.failure_penalty


def test_a_picked_block_stops_hiding_what_it_occluded():
    env = _scene([TABLE_ID] * 4, [1, 2], occluder={0: 3})
    env.step(np.array([F.PICK0 + 3]))
    assert env.below[0, 3] == HELD and env.vis[0, 0] == 1.0 and env.occluder[0, 0] == -1
