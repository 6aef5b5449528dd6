"""The deployed ``sac`` policy: hand-written beliefs, no simulator; and one real episode."""

import pytest

from nesy_maniskill.eval.episode import EpisodeRequest, EpisodeSpec
from nesy_maniskill.eval.runner import run_episode
from nesy_maniskill.policies import load_policy_config, make_policy
from nesy_maniskill.policies.sac import features as F
from nesy_maniskill.policies.sac.networks import NetConfig
from nesy_maniskill.policies.sac.training import Learner, SACConfig, save_checkpoint
from nesy_maniskill.symbolic.actions import ActionKind, ActionOutcome, SymbolicAction
from nesy_maniskill.symbolic.atoms import (
    Clear,
    ObjectEstimate,
    On,
    ProbabilisticSymbolicState,
    SymbolicState,
)
from nesy_maniskill.tasks.config import EnvConfig

OBJECTS = ("o0", "o1", "o2", "o3")
GOAL = (On("o1", "o2"), On("o2", "o3"))  # Simple Stack: o1 on o2 on o3


def _belief(atoms, p=0.97):
    est = {o: ObjectEstimate(o, (0.0, 0.1 * i, 0.02), (0.05, 0.05, 0.05)) for i, o in enumerate(OBJECTS)}
    return ProbabilisticSymbolicState.from_state(SymbolicState.from_atoms(OBJECTS, atoms), p, 0.01, est)


@pytest.fixture(scope="module")
def untrained(tmp_path_factory):
    path = tmp_path_factory.mktemp("sac") / "untrained.pt"
    save_checkpoint(path, Learner(SACConfig(net=NetConfig((16,)))), {"steps": 0, "curve": []})
    return str(path)


def test_it_acts_on_a_hand_written_belief_and_tracks_the_hand(untrained):
    policy = make_policy("sac", checkpoint=untrained)
    policy.reset(OBJECTS, GOAL, 0)
    for _ in range(5):  # the untrained actor's choices, all within the empty hand's actions
        d = policy.act(_belief([]))
        assert d.action is None or d.action.kind in (ActionKind.PICK, ActionKind.LOOK_CLOSER)
        assert d.action is None or set(d.action.args) <= set(OBJECTS)
        assert d.plan_ms > 0 and d.info["valid_actions"] == 4 + 4 + 1  # picks, looks, stop
    picked = SymbolicAction(ActionKind.PICK, ("o2",))
    d = policy.act(_belief([]), ActionOutcome(picked, True))
    assert d.action.kind is ActionKind.PLACE and d.action.args[0] == "o2"  # holding: only places
    assert d.info["valid_actions"] == 1 + 3  # the table and the other three objects
    d = policy.act(_belief([]), ActionOutcome(SymbolicAction(ActionKind.PLACE, ("o2", "o3")), True))
    assert d.action is None or d.action.kind is not ActionKind.PLACE


def test_actions_on_unlocated_objects_are_masked(untrained):
    policy = make_policy("sac", checkpoint=untrained)
    policy.reset(OBJECTS, GOAL, 0)
    full = _belief([])
    b = ProbabilisticSymbolicState(OBJECTS, full.probs, {o: e for o, e in full.estimates.items() if o != "o2"})
    for _ in range(5):
        d = policy.act(b)
        assert d.info["valid_actions"] == 3 + 3 + 1  # no pick or look of o2
        assert d.action is None or "o2" not in d.action.args


def test_a_refused_pick_is_masked_until_a_closer_look(untrained):
    policy = make_policy("sac", checkpoint=untrained)
    policy.reset(OBJECTS, GOAL, 0)
    pick = SymbolicAction(ActionKind.PICK, ("o2",))
    d = policy.act(_belief([]), ActionOutcome(pick, False, failure="too_wide"))
    assert d.info["valid_actions"] == 3 + 4 + 1 and d.action != pick  # pick(o2) masked, its look not
    d = policy.act(_belief([]), ActionOutcome(SymbolicAction(ActionKind.LOOK_CLOSER, ("o2",)), True))
    assert d.info["valid_actions"] == 4 + 4 + 1


def test_sampling_follows_the_episode_seed(untrained):
    """``greedy: false`` samples from a stream the episode's seed starts: the same seed
    samples the same actions after other episodes, different seeds draw differently."""
    policy = make_policy("sac", checkpoint=untrained, greedy=False)

    def decisions(seed):
        policy.reset(OBJECTS, GOAL, seed)
        return [policy.act(_belief([])).action for _ in range(8)]

    first = decisions(3)
    others = [decisions(seed) for seed in (4, 5, 6)]
    assert decisions(3) == first
    assert any(other != first for other in others)


def test_it_stops_when_the_belief_says_the_goal_holds(untrained):
    policy = make_policy("sac", checkpoint=untrained)
    policy.reset(OBJECTS, GOAL, 0)
    d = policy.act(_belief(list(GOAL)))
    assert d.action is None and "believed goal" in d.reason and d.info["stop"] == "believed_goal"
    policy.reset(OBJECTS, GOAL, 0)
    assert policy.act(_belief(list(GOAL), p=0.8)).info.get("stop") != "believed_goal"


def test_bad_settings_and_missing_checkpoints_are_named(tmp_path, untrained):
    with pytest.raises(ValueError, match="stop_at"):
        make_policy("sac", stop_at=0.0)
    with pytest.raises(FileNotFoundError, match="train --model sac"):
        make_policy("sac", checkpoint=str(tmp_path / "none.pt"))
    with pytest.raises(RuntimeError, match="reset"):
        make_policy("sac", checkpoint=untrained).act(_belief([]))


def test_the_trained_policy_builds_the_tower_from_the_bottom():
    """Closed loop on hand-written certain beliefs (the test applies pick / place itself): the
    shipped policy puts o2 on o3 before o1 on o2, and stops once the goal is believed."""
    policy = make_policy("sac", **load_policy_config("policies/sac.yaml"))
    policy.reset(OBJECTS, GOAL, 0)
    below: dict[str, str] = {}
    last, places = None, []
    for _ in range(12):
        atoms = [On(x, y) for x, y in below.items()] + [Clear(o) for o in OBJECTS if o not in below.values()]
        d = policy.act(_belief(atoms, p=0.99), last)
        if d.action is None:
            break
        kind, args = d.action.kind, d.action.args
        if kind is ActionKind.PICK:
            below.pop(args[0], None)
        elif kind is ActionKind.PLACE:
            places.append(args)
            if args[1] != "table":
                below[args[0]] = args[1]
        last = ActionOutcome(d.action, True)
    assert d.action is None and d.info["stop"] == "believed_goal", d.reason
    assert below == {"o1": "o2", "o2": "o3"} and places[0] == ("o2", "o3") and len(places) == 2


def test_the_table_covers_the_episode_objects_only(untrained):
    policy = make_policy("sac", checkpoint=untrained)
    policy.reset(OBJECTS, GOAL, 0)
    assert policy.slots == ("o1", "o2", "o3", "o0")
    with pytest.raises(ValueError, match="differ"):
        policy.act(ProbabilisticSymbolicState.from_state(SymbolicState.from_atoms(OBJECTS[:3], [])))
    assert F.NUM_ACTIONS == 122


@pytest.mark.slow
@pytest.mark.ycb
def test_a_smoke_episode_runs_end_to_end_on_sensor_only_perception():
    world = EnvConfig("simple_stack", object_set="ycb", num_objects=3, sensor="noisy", domain_randomization=True)
    spec = EpisodeSpec(task="simple_stack", env=world, policy="sac", seed=3, translator="rgbd", max_actions=3)
    result = run_episode(EpisodeRequest(spec))
    assert result.failure is None or not result.failure.startswith("error"), result.failure
    assert result.actions >= 1 and result.verdict is not None and result.verdict.goal_total == 2
    assert all(d.reason for d in result.decisions)
