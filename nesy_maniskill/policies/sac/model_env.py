"""The SAC agent's training world: the stacking POMDP's generative model, vectorised.

Many episodes run side by side as numpy arrays (``B`` envs x :data:`~.features.N` slots),
so a step of all of them costs a few array operations: the millions of model steps SAC
needs take minutes, where the simulator would take days.

**Dynamics** are the stacking POMDP's (:mod:`~nesy_maniskill.policies.pomdp.stacking_models`,
with its :class:`~nesy_maniskill.policies.pomdp.stacking_world.StackingModelConfig`):
pick(x) fails with ``pick_fail`` and always when something stands on x; place fails with
``place_fail`` and always on an occupied object, leaving the object in the hand; looks
change nothing; push(o, x) is unsafe unless o is a free block on the table and fails with
``push_fail``. Rewards: ``-step_cost`` per action, ``-failure_penalty`` more for a failed
pick / place or an unsafe push. Unlike the POMDP, reaching the goal does not end an
episode by itself: the agent must *believe* it is done, as it must when deployed. An
episode ends when the agent stops or its belief says the goal holds
(:func:`~.features.believed_goal`): ``+goal_reward`` if the goal truly holds (a
success), ``-failure_penalty`` if not; or after ``horizon`` actions (the protocol's
``max_actions``), truncated.

**Problems** are the task families' goal templates (Simple Stack, Deep Stack,
Clear+Stack, the paper's Complex Stack) over their object-count ranges, widened to
:data:`MAX_OBJECTS` in a share of episodes as the crowded variants are, with up to two
distractor pairs pre-stacked as the scenes' ``prestack_prob`` makes them (and the Clear
object covered), the goal false at reset; slots follow :func:`~.features.slot_order`.

**The belief simulator** (why it looks like perception). Perception hands the policy
calibrated atom probabilities whose errors are those measured for the sensor-only
``rgbd`` translator on the ``noisy`` sensor (``docs/results/perception_sensors/noisy.json``:
``confusion_at_half`` per relation, ECE 0.004). Each atom gets a latent score
``w ~ N(+d, 1)`` when true and ``N(-d, 1)`` when false, reported as the posterior
``p = sigmoid(lo + 2 d w)``; ``d`` and ``lo`` are solved so that ``P(p <= 0.5 | true)``
is the measured false-negative rate and ``P(p > 0.5 | false)`` the false-positive rate,
which makes the probabilities calibrated for a prior ``sigmoid(lo)`` and as sharp as the
measured confusion says. The latent noise persists from step to step (the same camera
sees the same scene the same way) and is redrawn only for atoms of objects that moved or
were looked at: repeating a view teaches nothing, a closer look does. Scene relations
come from a layout: stacks stand at random table positions (``CloseTo`` within 0.15 m,
``LeftOf`` by the y coordinate, as :mod:`~nesy_maniskill.symbolic.predicates` defines
them), ``Touching`` is stacking contact. An object is occluded at reset with
``occlusion_prob`` when a free non-goal block can stand in front of it (close to it):
its visibility drops below ``occluded_below`` and its On, Touching and Clear atoms read
0.5, as the perception reports what it cannot see; where it stands (CloseTo, LeftOf) stays
perceived, since the visible part locates it (and the POMDP's push needs CloseTo). **Information actions** follow the POMDP's
observation model: look_closer(x) on a visible x redraws x's atoms with both confusion
rates scaled by ``closer_factor``, and on an occluded x reveals nothing; a successful
push_obstacle(o, x) moves o away and, o being x's occluder, leaves x in plain view
(visible, closer rates). Moving an object brings it back to the scene camera's rates.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.special import expit
from scipy.stats import norm

from nesy_maniskill.policies.pomdp.stacking_world import StackingModelConfig
from nesy_maniskill.policies.sac import features as F
from nesy_maniskill.symbolic.atoms import Relation
from nesy_maniskill.symbolic.predicates import CLOSE_DIST, LEFT_MARGIN
from nesy_maniskill.tasks.scenes import MAX_OBJECTS, TABLE_REGION, GoalTemplate

N = F.N
TABLE_ID, HELD = -1, -2

FAMILIES: dict[str, tuple[str, tuple[int, int]]] = {
    "simple_stack": ("On(A,B), On(B,C)", (3, 6)),
    "deep_stack": ("On(A,B), On(C,D), On(D,E)", (5, 8)),
    "clear_stack": ("Clear(A), On(B,C)", (4, 7)),
    "complex_stack": ("On(A,B), On(C,D)", (5, 5)),
}
"""The task families' goal templates and object-count ranges (``tasks/stacking.py``, ``tasks/stacking.yaml``)."""

RGBD_NOISY_CONFUSION: dict[Relation, tuple[float, float]] = {
    Relation.ON: (7.36e-05, 0.0643),
    Relation.LEFT_OF: (0.00425, 0.0218),
    Relation.CLOSE_TO: (0.00499, 0.0436),
    Relation.CLEAR: (0.0292, 0.00456),
    Relation.TOUCHING: (0.0152, 0.00545),
}
"""(false positive, false negative) at 0.5 of the ``rgbd`` translator on the ``noisy`` sensor,
1,000 YCB scenes (``docs/results/perception_sensors/noisy.json``, ``extras.rgbd.confusion_at_half``)."""


@dataclass(frozen=True)
class ModelEnvConfig:
    """The training world's settings; the POMDP constants are the ``pomcp`` policy's measured ones."""

    model: StackingModelConfig = field(default_factory=lambda: StackingModelConfig(
        pick_fail=0.006, place_fail=0.004, push_fail=0.05))
    families: tuple[str, ...] = tuple(FAMILIES)
    horizon: int = 20
    crowded_prob: float = 0.25
    prestack_prob: float = 0.5
    occlusion_prob: float = 0.15
    stop_at: float = 0.9

    def __post_init__(self) -> None:
        bad = [f for f in self.families if f not in FAMILIES]
        if bad or not self.families:
            raise ValueError(f"unknown task families {bad}; valid: {sorted(FAMILIES)}")
        if self.horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {self.horizon}")
        for name in ("crowded_prob", "prestack_prob", "occlusion_prob"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"{name} must lie in [0, 1], got {getattr(self, name)}")


def _score_params(fp: float, fn: float) -> tuple[float, float]:
    """``(d, lo)`` of the latent-score model that has these confusion rates (module doc)."""
    hi, low = norm.ppf(1 - max(fp, 1e-9)), norm.ppf(max(fn, 1e-9))
    d, w_star = (hi - low) / 2, (hi + low) / 2
    return float(d), float(-2 * d * w_star)


_REL_ORDER = (*F.PAIR_RELATIONS, Relation.CLEAR)


@dataclass(frozen=True)
class Step:
    """What one :meth:`ModelEnv.step` returns, per episode (arrays of ``B``): ``terminated``
    (stopped: success or not), ``truncated`` (horizon), ``family`` of the episode that stepped."""

    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    success: np.ndarray
    family: np.ndarray
    obs: np.ndarray  # the observation after the step (an ended episode's last one)
    mask: np.ndarray


class ModelEnv:
    """``batch`` stacking episodes in lock-step; :meth:`observe` / :meth:`step` as arrays."""

    def __init__(self, batch: int, config: ModelEnvConfig | None = None, seed: int = 0) -> None:
        self.B, self.cfg = batch, config or ModelEnvConfig()
        self.rng = np.random.default_rng(seed)
        m = self.cfg.model
        base = np.array([_score_params(*RGBD_NOISY_CONFUSION[r]) for r in _REL_ORDER])
        closer = np.array([_score_params(fp * m.closer_factor, fn * m.closer_factor)
                           for fp, fn in (RGBD_NOISY_CONFUSION[r] for r in _REL_ORDER)])
        self._d = np.stack([base[:, 0], closer[:, 0]])  # (2 sharpness, 5 relations)
        self._lo = np.stack([base[:, 1], closer[:, 1]])
        self._templates = [GoalTemplate.parse(FAMILIES[f][0]) for f in self.cfg.families]
        B = batch
        self.below = np.full((B, N), TABLE_ID, dtype=np.int64)
        self.present = np.zeros((B, N), dtype=bool)
        self.pos = np.zeros((B, N, 2))
        self.vis = np.ones((B, N))
        self.occluder = np.full((B, N), -1, dtype=np.int64)
        self.sharp = np.zeros((B, N), dtype=bool)
        self.eps = np.zeros((B, 5, N, N))
        self.goal_below = np.full((B, N), -3, dtype=np.int64)
        self.goal_clear = np.zeros((B, N), dtype=bool)
        self.family = np.zeros(B, dtype=np.int64)
        self.t = np.zeros(B, dtype=np.int64)
        for b in range(B):
            self._reset(b)

    # ------------------------------------------------------------------ problems
    @property
    def held(self) -> np.ndarray:
        h = self.below == HELD
        return np.where(h.any(axis=1), h.argmax(axis=1), F.EMPTY)

    @property
    def goal_objects(self) -> np.ndarray:
        return F.goal_objects(self.goal_below, self.goal_clear)

    def _table_pos(self, k: int) -> np.ndarray:
        (x0, x1), (y0, y1) = TABLE_REGION
        return np.stack([self.rng.uniform(x0, x1, k), self.rng.uniform(y0, y1, k)], axis=-1)

    def _reset(self, b: int) -> None:
        cfg, rng = self.cfg, self.rng
        f = int(rng.integers(len(cfg.families)))
        template = self._templates[f]
        lo, hi = FAMILIES[cfg.families[f]][1]
        if rng.random() < cfg.crowded_prob:
            hi = MAX_OBJECTS
        n = int(rng.integers(lo, hi + 1))
        var = {v: i for i, v in enumerate(template.variables)}  # goal objects take the first slots
        gb = np.full(N, -3, dtype=np.int64)
        gc = np.zeros(N, dtype=bool)
        for x, y in template.supports.items():
            gb[var[x]] = var[y]
        for x in template.cleared:
            gc[var[x]] = True
        while True:
            below = np.full(N, TABLE_ID, dtype=np.int64)
            covered = [var[x] for x in template.cleared]
            for x in covered:  # a Clear goal's object starts covered
                top = [t for t in range(n) if t != x and below[t] == TABLE_ID and t not in below
                       and t not in covered]
                below[int(rng.choice(top))] = x
            for _ in range(int(rng.binomial(2, cfg.prestack_prob))):
                free = [t for t in range(n) if below[t] == TABLE_ID and t not in below]
                if len(free) >= 2:
                    t, s = rng.choice(free, 2, replace=False)
                    below[t] = s
            if not self._goal_true(below[None], gb[None], gc[None])[0]:
                break
        self.below[b], self.goal_below[b], self.goal_clear[b] = below, gb, gc
        self.present[b] = np.arange(N) < n
        self.pos[b] = self._table_pos(N)
        self.vis[b] = np.where(self.present[b], rng.uniform(0.55, 1.0, N), 0.0)
        self.occluder[b] = -1
        goal_objs = set(var.values())
        for _ in range(N):  # stacked objects stand where their base stands
            on = self.below[b] >= 0
            self.pos[b, on] = self.pos[b, self.below[b, on]]
        for i in range(n):
            if rng.random() >= cfg.occlusion_prob:
                continue
            cands = [o for o in range(n) if o != i and o not in goal_objs and below[o] == TABLE_ID
                     and o not in below and o not in self.occluder[b] and self.occluder[b, o] < 0
                     and below[i] != o]
            if not cands:
                continue
            o = int(rng.choice(cands))
            ang = rng.uniform(0, 2 * np.pi)
            self.pos[b, o] = self.pos[b, i] + 0.08 * np.array([np.cos(ang), np.sin(ang)])
            self.occluder[b, i] = o
            self.vis[b, i] = rng.uniform(0.1, OCCLUDED_VIS_MAX)
        self.sharp[b] = False
        self.eps[b] = rng.standard_normal((5, N, N))
        self.family[b] = f
        self.t[b] = 0

    @staticmethod
    def _goal_true(below: np.ndarray, gb: np.ndarray, gc: np.ndarray) -> np.ndarray:
        on_ok = np.where(gb >= -1, below == gb, True).all(axis=1)
        covered = np.zeros(below.shape, dtype=bool)
        r, c = np.nonzero(below >= 0)
        covered[r, below[r, c]] = True
        clear_ok = ~(gc & (covered | (below == HELD))).any(axis=1)
        return on_ok & clear_ok & ~(below == HELD).any(axis=1)

    def goal_true(self) -> np.ndarray:
        return self._goal_true(self.below, self.goal_below, self.goal_clear)

    # ------------------------------------------------------------------ beliefs
    def belief(self) -> F.BeliefArrays:
        """The simulated perception of every episode's current configuration (module doc)."""
        below = self.below
        on = below[:, :, None] == np.arange(N)[None, None, :]
        eye = np.eye(N, dtype=bool)
        pair_present = self.present[:, :, None] & self.present[:, None, :] & ~eye
        xy = self.pos
        dxy = np.linalg.norm(xy[:, :, None] - xy[:, None, :], axis=-1)
        stacked = on | on.transpose(0, 2, 1)
        held = below == HELD
        in_scene = ~held[:, :, None] & ~held[:, None, :]
        close = (dxy < CLOSE_DIST) & in_scene
        left = (xy[:, :, None, 1] - xy[:, None, :, 1] > LEFT_MARGIN) & ~stacked & in_scene
        truth = np.stack([on, left, close, stacked], axis=1)  # F.PAIR_RELATIONS order
        clear_t = ~on.any(axis=1)
        sharp = (self.sharp[:, :, None] | self.sharp[:, None, :]).astype(np.int64)
        d = self._d[sharp[:, None], np.arange(4)[None, :, None, None]]
        lo = self._lo[sharp[:, None], np.arange(4)[None, :, None, None]]
        sign = np.where(truth, 1.0, -1.0)
        pairs = expit(lo + 2 * d * (sign * d + self.eps[:, :4]))
        occ = self.vis < F.OCCLUDED_BELOW
        occ_pair = occ[:, :, None] | occ[:, None, :]
        support = np.array([True, False, False, True])[None, :, None, None]  # On, Touching
        pairs = np.where(occ_pair[:, None] & support, 0.5, pairs) * pair_present[:, None]
        s1 = self.sharp.astype(np.int64)
        d1, lo1 = self._d[s1, 4], self._lo[s1, 4]
        clear = expit(lo1 + 2 * d1 * (np.where(clear_t, 1.0, -1.0) * d1 + self.eps[:, 4, :, 0]))
        clear = np.where(occ, 0.5, clear) * self.present
        return F.BeliefArrays(pairs.astype(np.float32), clear.astype(np.float32),
                              (self.vis * self.present).astype(np.float32), self.present.copy())

    def observe(self) -> tuple[np.ndarray, np.ndarray, F.BeliefArrays]:
        """``(features (B, FEATURE_SIZE), valid-action mask (B, NUM_ACTIONS), belief)``."""
        b = self.belief()
        held = self.held
        return (F.flatten(b, self.goal_below, self.goal_clear, held),
                F.valid_actions(b, self.goal_objects, held), b)

    def _redraw(self, rows: np.ndarray, objs: np.ndarray) -> None:
        if rows.size == 0:
            return
        k = rows.size
        self.eps[rows, :, objs, :] = self.rng.standard_normal((k, 5, N))
        self.eps[rows, :, :, objs] = self.rng.standard_normal((k, 5, N))

    # ------------------------------------------------------------------ dynamics
    def step(self, actions: np.ndarray) -> Step:
        """Apply one action per episode.

        Ended episodes stay as they ended (``Step.obs`` is their last observation) until
        :meth:`reset_ended`; actions must be valid under the last observation's mask."""
        m, rng, B = self.cfg.model, self.rng, self.B
        a = np.asarray(actions, dtype=np.int64)
        rows = np.arange(B)
        reward = np.full(B, -m.step_cost)
        fail = np.zeros(B, dtype=bool)
        u = rng.random(B)
        covered = np.zeros((B, N), dtype=bool)
        r, c = np.nonzero(self.below >= 0)
        covered[r, self.below[r, c]] = True
        held = self.held

        pick = (a >= F.PICK0) & (a < F.PLACE0)
        x = np.clip(a - F.PICK0, 0, N - 1)
        ok = pick & ~covered[rows, x] & (u >= m.pick_fail)
        fail |= pick & ~ok
        self.below[rows[ok], x[ok]] = HELD
        self.vis[rows[ok], x[ok]] = 1.0
        self.occluder[rows[ok], x[ok]] = -1
        self.sharp[rows[ok], x[ok]] = False
        self._redraw(rows[ok], x[ok])
        gone = ok[:, None] & (self.occluder == x[:, None])  # what the picked block hid is seen
        self.vis[gone] = 1.0
        self.occluder[gone] = -1

        place = (a >= F.PLACE0) & (a < F.LOOK0)
        y = a - F.PLACE0 - 1  # -1: the table
        h = np.maximum(held, 0)
        blocked = (y >= 0) & covered[rows, np.clip(y, 0, N - 1)]
        ok = place & ~blocked & (u >= m.place_fail)
        fail |= place & ~ok
        ri = rows[ok]
        self.below[ri, h[ok]] = y[ok]
        yi = np.clip(y[ok], 0, N - 1)
        self.pos[ri, h[ok]] = np.where((y[ok] >= 0)[:, None], self.pos[ri, yi], self._table_pos(ri.size))
        self._redraw(ri, h[ok])
        self._redraw(ri[y[ok] >= 0], yi[y[ok] >= 0])

        look = (a >= F.LOOK0) & (a < F.PUSH0)
        x = np.clip(a - F.LOOK0, 0, N - 1)
        seen = look & (self.vis[rows, x] >= F.OCCLUDED_BELOW)
        self.sharp[rows[seen], x[seen]] = True
        self._redraw(rows[seen], x[seen])

        push = (a >= F.PUSH0) & (a < F.STOP)
        k = np.clip(a - F.PUSH0, 0, N * (N - 1) - 1)
        o, x = F._PUSH_O[k], F._PUSH_X[k]
        safe = (self.below[rows, o] == TABLE_ID) & ~covered[rows, o]
        fail |= push & ~safe
        moved = push & safe & (u >= m.push_fail)
        ri = rows[moved]
        self.pos[ri, o[moved]] = self._table_pos(ri.size)
        revealed = moved & (self.occluder[rows, x] == o)
        self.vis[rows[revealed], x[revealed]] = 1.0
        self.occluder[rows[revealed], x[revealed]] = -1
        self.sharp[rows[revealed], x[revealed]] = True
        self._redraw(ri, o[moved])
        self._redraw(rows[revealed], x[revealed])

        reward -= m.failure_penalty * fail
        self.t += 1
        b = self.belief()
        stop = (a == F.STOP) | F.believed_goal(b, self.goal_below, self.goal_clear, self.held, self.cfg.stop_at)
        success = stop & self.goal_true()
        reward += np.where(stop, np.where(success, m.goal_reward, -m.failure_penalty), 0.0)
        truncated = ~stop & (self.t >= self.cfg.horizon)
        held = self.held
        return Step(reward, stop, truncated, success, self.family.copy(),
                    F.flatten(b, self.goal_below, self.goal_clear, held),
                    F.valid_actions(b, self.goal_objects, held))

    def reset_ended(self, ended: np.ndarray) -> None:
        """Start new episodes where ``ended`` (after a :meth:`step` that ended them)."""
        for i in np.nonzero(ended)[0]:
            self._reset(int(i))


OCCLUDED_VIS_MAX = 0.45
"""Occluded objects' visibility is drawn from [0.1, this): below ``occluded_below``."""
