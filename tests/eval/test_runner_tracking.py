"""The runner carries what the skills report into the belief every policy and skill gets.

No simulator: the env, perceiver, skills and policy are stand-ins that script one episode
(pick a, place a on b, then stop) and record what they were handed.
"""

from types import SimpleNamespace

import pytest

import nesy_maniskill.eval.runner as runner
import nesy_maniskill.policies as policies
from nesy_maniskill.eval.episode import EpisodeRequest, EpisodeSpec
from nesy_maniskill.policies.base import Decision
from nesy_maniskill.skills.result import SkillResult
from nesy_maniskill.symbolic.actions import ActionKind, ActionOutcome, Moved, SymbolicAction
from nesy_maniskill.symbolic.atoms import (
    ObjectEstimate,
    On,
    ProbabilisticSymbolicState,
    SymbolicState,
    diagonal_covariance,
)
from nesy_maniskill.tasks.config import EnvConfig

OBJECTS = ("a", "b")
PLACED = ObjectEstimate("a", (0.0, 0.0, 0.075), (0.04, 0.04, 0.05), visibility=0.0,
                        covariance=diagonal_covariance(0.003, 0.003, 0.001, 0.09))
SCRIPT = [SymbolicAction(ActionKind.PICK, ("a",)), SymbolicAction(ActionKind.PLACE, ("a", "b")), None]


def _view(a_x: float | None) -> ProbabilisticSymbolicState:
    """A scene view: b on the table, a at x = ``a_x`` (unseen where None)."""
    cov = diagonal_covariance(0.004, 0.004, 0.003, 0.1)
    estimates = {"b": ObjectEstimate("b", (0.0, 0.0, 0.025), (0.06, 0.06, 0.05), visibility=0.9, covariance=cov)}
    if a_x is not None:
        estimates["a"] = ObjectEstimate("a", (a_x, 0.0, 0.075), (0.04, 0.04, 0.05), visibility=0.6, covariance=cov)
    return ProbabilisticSymbolicState.from_state(SymbolicState.from_atoms(OBJECTS, []), 0.9, 0.1, estimates)


class World:
    """The env, perceiver, skills and policy of one scripted episode."""

    def __init__(self, views: list[ProbabilisticSymbolicState]):
        self.views, self.acted_on, self.executed_on = list(views), [], []
        base = SimpleNamespace(object_names=OBJECTS, goal=(On("a", "b"),), evaluate=lambda: {"success": [False]},
                               symbolic_state=lambda: SymbolicState.from_atoms(OBJECTS, []))
        self.env = SimpleNamespace(unwrapped=base, reset=lambda seed: None)

    # the perceiver
    def reseed(self, seed: int) -> None:
        pass

    def perceive(self):
        return SimpleNamespace(belief=self.views.pop(0), frame=None, mrf=None, ms_total=1.0)

    # the skills
    def execute(self, action: SymbolicAction, estimates) -> SkillResult:
        self.executed_on.append(dict(estimates))
        outcome = ActionOutcome(action, True, steps=10)
        return SkillResult(outcome, moved=Moved("a", PLACED if action.kind is ActionKind.PLACE else None))

    def settle_and_evaluate(self) -> dict:
        return {"success": [True], "goal_atoms_satisfied": [1], "objects_static": [True], "is_grasping": [False]}

    # the policy
    needs_oracle_perception, translator, refine_with_mrf, reads_frames = False, None, True, False

    def reset(self, objects, goal, seed) -> None:
        pass

    def act(self, belief, last) -> Decision:
        self.acted_on.append(belief)
        return Decision(SCRIPT[len(self.acted_on) - 1], "scripted")


class RefiningWorld(World):
    """Its pick looks first: it hands a wrist view to the runner's refiner and reports the look."""

    def __init__(self, views):
        super().__init__(views)
        self.refiner, self.fused_into = None, []

    def look_closer(self, belief, capture):  # the perceiver
        self.fused_into.append((belief, capture))
        return SimpleNamespace(belief=_view(0.05))

    def execute(self, action, estimates) -> SkillResult:
        result = super().execute(action, estimates)
        if action.kind is not ActionKind.PICK:
            return result
        refined = self.refiner("wrist view")["a"]
        info = {"grasp_p": 0.4, "refine": {"p_before": 0.4, "after": list(refined.position), "p_after": 0.99}}
        return SkillResult(ActionOutcome(action, True, steps=10, info=info), moved=result.moved)


def _run(monkeypatch, views, kind=World):
    world = kind(views)

    def skills(env, robot, video_dir, seed, refiner):
        world.refiner = refiner
        return world, None

    monkeypatch.setattr(policies, "make_policy", lambda name, **settings: world)
    monkeypatch.setattr(runner, "_world", lambda spec, translator, cache, mrf: (world.env, world))
    monkeypatch.setattr(runner, "_skills", skills)
    spec = EpisodeSpec(task="simple_stack", env=EnvConfig("simple_stack"), policy="scripted", seed=0)
    result = runner.run_episode(EpisodeRequest(spec))
    assert result.success
    world.result = result
    return world


def test_the_placed_objects_commanded_pose_reaches_the_policy_when_the_view_misses_it(monkeypatch):
    world = _run(monkeypatch, [_view(0.1), _view(-0.3), _view(None)])  # a: on the table, held, covered
    first, holding, placed = world.acted_on
    assert first.estimates["a"] == _view(0.1).estimates["a"]  # nothing moved yet: the view's
    assert holding.estimates["a"] == _view(-0.3).estimates["a"]  # held: as the view says
    carried = placed.estimates["a"]
    assert carried.position == PLACED.position and carried.covariance == PLACED.covariance
    assert placed.estimates["b"] == _view(None).estimates["b"]  # untouched: the view's
    assert world.executed_on[1]["a"] == holding.estimates["a"]  # the skills get the same belief


def test_a_consistent_view_is_fused_with_the_report(monkeypatch):
    world = _run(monkeypatch, [_view(0.1), _view(-0.3), _view(0.002)])
    est = world.acted_on[2].estimates["a"]
    assert 0.0 < est.position[0] < 0.002 and est.position_std[0] < PLACED.position_std[0]
    assert est.position[0] == pytest.approx(0.002 * 0.003**2 / (0.003**2 + 0.004**2), abs=1e-6)


def test_a_picks_look_is_fused_into_the_current_belief_and_kept_in_the_decision(monkeypatch):
    world = _run(monkeypatch, [_view(0.1), _view(-0.3), _view(None)], RefiningWorld)
    ((belief, capture),) = world.fused_into  # the refiner fused the pick's view into the belief it was decided on
    assert belief is world.acted_on[0] and capture == "wrist view"
    pick = world.result.decisions[0]
    assert pick.info["grasp_p"] == 0.4
    assert pick.info["refine"] == {"p_before": 0.4, "after": [0.05, 0.0, 0.075], "p_after": 0.99}
    assert "refine" not in world.result.decisions[1].info  # the place looked at nothing
