"""The ``pomcp`` and ``despot`` policies on hand-written beliefs (no simulator)."""

import json
from dataclasses import replace

import numpy as np
import pytest

from nesy_maniskill.jobs.bench.pomdp import main as bench_main
from nesy_maniskill.planning import plan
from nesy_maniskill.policies import load_policy_config
from nesy_maniskill.policies.pomdp import (
    DESPOTConfig,
    DESPOTPolicy,
    POMCPConfig,
    POMCPPolicy,
    StackingModelConfig,
)
from nesy_maniskill.policies.pomdp.stacking_models import StackingPOMDP
from nesy_maniskill.symbolic import (
    ActionKind,
    ActionOutcome,
    ObjectEstimate,
    On,
    ProbabilisticSymbolicState,
    Relation,
    SymbolicAction,
    SymbolicState,
)

OBJS = ("a", "b", "c", "d")
GOAL = (On("a", "b"), On("b", "c"))
FAST = {POMCPPolicy: {"sims": 3000}, DESPOTPolicy: {"sims": 40, "scenarios": 50}}


def make(cls, **settings):
    policy = cls(**{"time_budget_s": None, **FAST[cls], **settings})
    policy.reset(OBJS, GOAL, 0)
    return policy


def certain(atoms):
    return ProbabilisticSymbolicState.from_state(SymbolicState.from_atoms(OBJS, atoms))


def _uncertain_belief():
    """Certain but for P(On(c, b)) = 0.3: the searches' values depend on their draws."""
    base = certain([])
    on = np.array(base.probs[Relation.ON], copy=True)
    on[2, 1] = 0.3
    return base.with_probs({**base.probs, Relation.ON: on})


def test_shipped_configs_load_with_literature_defaults():
    pomcp = POMCPPolicy(**load_policy_config("policies/pomcp.yaml"))
    despot = DESPOTPolicy(**load_policy_config("policies/despot.yaml"))
    assert pomcp.name == "pomcp" and despot.name == "despot"
    assert pomcp.config.discount == despot.config.discount == 0.95
    # deterministic budgets: counts, no clock (about what 1 s gave on this machine)
    assert pomcp.config.time_budget_s is None and despot.config.time_budget_s is None
    assert (pomcp.config.sims, despot.config.sims) == (20_000, 1_000)
    assert despot.config.scenarios == 500 and despot.config.xi == 0.95
    assert isinstance(pomcp.config.model, StackingModelConfig)
    # the solvers' settings are the literature defaults; the model carries measured rates
    assert replace(pomcp.config, model=StackingModelConfig()) == POMCPConfig()
    assert replace(despot.config, model=StackingModelConfig()) == DESPOTConfig()
    assert pomcp.config.model == despot.config.model
    assert pomcp.config.model.pick_fail < StackingModelConfig().pick_fail


def test_bad_settings_raise_clear_errors():
    with pytest.raises(TypeError, match="colour"):
        POMCPPolicy(colour="red")
    with pytest.raises(ValueError, match="budget"):
        DESPOTPolicy(time_budget_s=None, sims=None)
    with pytest.raises(ValueError, match="pick_fail"):
        POMCPPolicy(model={"pick_fail": 1.5})
    with pytest.raises(ValueError, match="stop_at"):
        DESPOTPolicy(stop_at=0.0)
    with pytest.raises(RuntimeError, match="reset"):
        POMCPPolicy().act(certain([]))


@pytest.mark.parametrize("cls", [POMCPPolicy, DESPOTPolicy])
def test_certain_belief_acts_on_the_optimal_plan(cls):
    policy = make(cls)
    d = policy.act(certain([On("d", "c")]))
    assert d.action == plan(SymbolicState.from_atoms(OBJS, [On("d", "c")]), GOAL).plan[0]
    assert d.info["sims"] == FAST[cls]["sims"] and d.info["p_goal"] == 0.0
    assert d.plan_ms >= d.info["search_ms"] > 0 and d.uncertainty == pytest.approx(0.0)
    assert policy.name.upper() in d.reason


@pytest.mark.parametrize("cls", [POMCPPolicy, DESPOTPolicy])
def test_stops_when_the_goal_holds_and_tracks_the_hand(cls):
    policy = make(cls)
    d = policy.act(certain([On("a", "b"), On("b", "c")]))
    assert d.action is None and "goal holds" in d.reason
    # holding d after a successful pick: only places are possible, and d goes to the table
    picked = ActionOutcome(SymbolicAction(ActionKind.PICK, ("d",)), success=True)
    d = make(cls).act(certain([On("d", "c")]), picked)
    assert d.action == SymbolicAction(ActionKind.PLACE, ("d", "table"))
    # the skills' own report of the hand wins over the inference from the action
    lost = ActionOutcome(SymbolicAction(ActionKind.PICK, ("d",)), success=True, info={"holding": None})
    d = make(cls).act(certain([On("d", "c")]), lost)
    assert d.action.kind is ActionKind.PICK


def test_despot_looks_before_risking_a_place_onto_a_covered_block():
    """P(On(c, b)) = 0.3: placing a on b blindly fails 30 % of the time (-10), unstacking
    c blindly wastes two steps 70 % of the time; one closer look is cheaper than both."""
    belief = _uncertain_belief()
    for seed in range(3):
        policy = DESPOTPolicy(time_budget_s=None, sims=30, scenarios=100, seed=seed)
        policy.reset(OBJS, (On("a", "b"),), 0)
        d = policy.act(belief)
        assert d.action.kind is ActionKind.LOOK_CLOSER and d.action.args[0] in ("b", "c")
        assert not d.info["used_default"] and d.info["lower"] <= d.info["upper"] + 1e-9


@pytest.mark.parametrize("cls", [POMCPPolicy, DESPOTPolicy])
def test_the_episode_seed_fixes_the_decisions(cls):
    """``reset(..., seed)`` restarts the particle and search streams from the episode's
    seed: the same seed decides the same whatever ran before (other episodes on the same
    policy, or a fresh policy), and different seeds draw different searches."""
    belief, key = _uncertain_belief(), ("q" if cls is POMCPPolicy else "bounds")

    def decide(policy, seed):
        policy.reset(OBJS, GOAL, seed)
        d = policy.act(belief)
        return d.action, d.info["p_goal"], d.info[key]

    policy = make(cls, sims=FAST[cls]["sims"] // 10)
    first = decide(policy, 7)
    others = [decide(policy, seed) for seed in (1, 2, 3)]
    assert decide(policy, 7) == first
    assert decide(make(cls, sims=FAST[cls]["sims"] // 10), 7) == first
    assert any(other != first for other in others)


@pytest.mark.parametrize("cls", [POMCPPolicy, DESPOTPolicy])
def test_time_budget_bounds_the_decision(cls):
    """Searches run until the budget is spent and stop soon after (generous slack: the
    machine may be shared; speed itself is the benchmark's business)."""
    policy = cls(time_budget_s=0.2, sims=None, **({"scenarios": 50} if cls is DESPOTPolicy else {}))
    policy.reset(OBJS, GOAL, 0)
    policy.act(certain([On("d", "c")]))  # one-off costs (first model build) out of the timed call
    policy.reset(OBJS, GOAL, 0)
    d = policy.act(certain([On("d", "c")]))
    assert d.info["sims"] > 0 and d.action is not None
    assert 200 <= d.info["search_ms"] < 2000 or d.info.get("upper", 1) - d.info.get("lower", 0) < 1e-3


def test_benchmark_writes_rows(tmp_path, capsys):
    out = tmp_path / "pomdp.json"
    assert bench_main(["--objects", "3", "4", "--problems", "1", "--sims", "20",
                       "--scenarios", "20", "--json", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert {(r["solver"], r["objects"]) for r in rows} <= {(s, n) for s in ("pomcp", "despot")
                                                            for n in (3, 4)}
    assert rows and all(r["sims_per_s"] > 0 and r["ms_per_decision"] > 0 for r in rows)
    assert "sims/s" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        bench_main(["--sims", "0"])


@pytest.mark.parametrize("cls", [POMCPPolicy, DESPOTPolicy])
def test_actions_on_unlocated_objects_are_not_planned(cls):
    """d covers c, so the plan starts with pick(d); the perception found every object but
    d (no estimate): no action on d is planned or chosen (the skills would reject it)."""
    start = SymbolicState.from_atoms(OBJS, [On("d", "c")])
    est = {o: ObjectEstimate(o, (0.0, 0.1 * i, 0.03), (0.05,) * 3) for i, o in enumerate(OBJS) if o != "d"}
    b = ProbabilisticSymbolicState(OBJS, certain([On("d", "c")]).probs, est)
    policy = make(cls)
    world = policy.world
    model = StackingPOMDP.of(world, b)
    runnable = [world.actions[a] for a in model.policy.actions(world.config_of(start))]
    assert runnable and all("d" not in a.args for a in runnable)
    assert world.actions[model.policy.rollout(world.config_of(start), None)] in runnable
    d = policy.act(b)
    assert d.action is not None and "d" not in d.action.args


@pytest.mark.parametrize("cls", [POMCPPolicy, DESPOTPolicy])
def test_a_refused_action_waits_for_a_renewed_estimate(cls):
    """pick(d) refused as too wide: the next decisions plan without it (a miss would not
    block it), until a closer look at d renews its estimate."""
    b = certain([On("d", "c")])
    pick_d = SymbolicAction(ActionKind.PICK, ("d",))
    policy = make(cls)
    assert policy.act(b).action == pick_d
    d = policy.act(b, ActionOutcome(pick_d, success=False, failure="too_wide"))
    assert d.action != pick_d and d.info["refused"] == ["pick(d) (too_wide)"] and "too_wide" in d.reason
    model = StackingPOMDP.of(policy.world, b, None, policy.refused.actions)
    start = policy.world.config_of(SymbolicState.from_atoms(OBJS, [On("d", "c")]))
    assert policy.world.action_id[pick_d] not in model.policy.actions(start)
    looked = ActionOutcome(SymbolicAction(ActionKind.LOOK_CLOSER, ("d",)), success=True)
    assert policy.act(b, looked).action == pick_d and not policy.refused.barred
    missed = make(cls)
    missed.act(b)
    assert missed.act(b, ActionOutcome(pick_d, success=False, failure="grasp_missed")).action == pick_d


@pytest.mark.parametrize("cls", [POMCPPolicy, DESPOTPolicy])
def test_shipped_budgets_decide_the_same_for_a_seed(cls):
    """The shipped settings count simulations / trials: two fresh policies decide the same
    on the same belief and seed, search figures included (a clock budget would not)."""
    config = "policies/pomcp.yaml" if cls is POMCPPolicy else "policies/despot.yaml"
    settings = {**load_policy_config(config), **({"scenarios": 100} if cls is DESPOTPolicy else {})}
    key = "q" if cls is POMCPPolicy else "bounds"

    def decide():
        policy = cls(**settings)
        policy.reset(OBJS, GOAL, 3)
        d = policy.act(_uncertain_belief())
        return d.action, d.info["sims"], d.info[key]

    first = decide()
    assert first[1] > 0 and decide() == first
