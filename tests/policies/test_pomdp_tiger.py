"""Our POMCP and DESPOT on the Tiger problem, against pomdp-py and the exact solution.

Tiger (Kaelbling, Littman & Cassandra 1998): a tiger is behind the left or right door;
listening costs 1 and reports the right side with probability 0.85; opening the
tiger's door costs 100, the other door pays 10, and opening resets the problem. With
discount 0.95 the optimal policy listens until one side leads by two growls.
"""

import math
import random

import pytest

from nesy_maniskill.policies.pomdp import (
    DESPOT,
    POMCP,
    POMDP,
    Agent,
    ObservationModel,
    ParticleBelief,
    PolicyModel,
    RewardModel,
    TransitionModel,
)

LEFT, RIGHT = "tiger-left", "tiger-right"
LISTEN, OPEN_LEFT, OPEN_RIGHT = "listen", "open-left", "open-right"
ACTIONS = (OPEN_LEFT, OPEN_RIGHT, LISTEN)
NOISE, DISCOUNT = 0.15, 0.95
DEPTH = 4  # search depth of every test: the exact 4-step policy is the optimal one


class TigerTransition(TransitionModel):
    def sample(self, state, action, rng):
        if action == LISTEN:
            return state
        return LEFT if rng.random() < 0.5 else RIGHT


class TigerObservation(ObservationModel):
    def sample(self, next_state, action, rng):
        right = 1 - NOISE if action == LISTEN else 0.5
        if rng.random() < right:
            return next_state
        return RIGHT if next_state == LEFT else LEFT

    def probability(self, observation, next_state, action):
        if action != LISTEN:
            return 0.5
        return 1 - NOISE if observation == next_state else NOISE


class TigerReward(RewardModel):
    def reward(self, state, action, next_state):
        if action == LISTEN:
            return -1.0
        tiger_door = OPEN_LEFT if state == LEFT else OPEN_RIGHT
        return -100.0 if action == tiger_door else 10.0


class TigerPolicy(PolicyModel):
    """Uniformly random rollouts (pomdp-py's Tiger default); a DESPOT default of ``fixed``."""

    def __init__(self, fixed=None):
        self.fixed = fixed

    def actions(self, state):
        return ACTIONS

    def rollout(self, state, rng):
        return self.fixed or ACTIONS[int(rng.random() * 3)]


def tiger_agent(p_left=0.5, n=1000, seed=0, fixed=None):
    model = POMDP(TigerTransition(), TigerObservation(), TigerReward(), TigerPolicy(fixed))
    belief = ParticleBelief.from_distribution({LEFT: p_left, RIGHT: 1 - p_left}, n, random.Random(seed))
    return Agent(model, belief)


def exact_tiger(horizon=None, k_max=12):
    """The optimal action and value per growl lead k (#left - #right), by value iteration.

    The belief after a lead of k is ``P(left) = 1 / (1 + (NOISE / (1 - NOISE))^k)``, and
    opening resets the lead to 0, so the belief MDP lives on k in [-k_max, k_max].
    ``horizon`` steps of backups solve the finite-horizon problem the solvers' depth
    limit poses; ``None`` iterates to the discounted infinite-horizon fixed point.
    """
    ks = range(-k_max, k_max + 1)
    r = NOISE / (1 - NOISE)
    p_left = {k: 1 / (1 + r**k) for k in ks}
    v = dict.fromkeys(ks, 0.0)
    for _ in range(horizon or 2000):
        q = {}
        for k in ks:
            pl = p_left[k]
            p_hear_left = pl * (1 - NOISE) + (1 - pl) * NOISE
            up, down = min(k + 1, k_max), max(k - 1, -k_max)
            q[k] = {
                LISTEN: -1 + DISCOUNT * (p_hear_left * v[up] + (1 - p_hear_left) * v[down]),
                OPEN_LEFT: pl * -100 + (1 - pl) * 10 + DISCOUNT * v[0],
                OPEN_RIGHT: (1 - pl) * -100 + pl * 10 + DISCOUNT * v[0],
            }
        v = {k: max(q[k].values()) for k in ks}
    return {k: max(q[k], key=q[k].get) for k in ks}, v, q


def test_exact_solution_listens_until_a_two_growl_lead():
    policy, v, _ = exact_tiger()
    assert policy[0] == policy[1] == policy[-1] == LISTEN
    assert policy[2] == OPEN_RIGHT and policy[-2] == OPEN_LEFT
    assert v[0] == pytest.approx(19.37, abs=0.01)  # the value the POMDP literature reports
    short, _, q = exact_tiger(horizon=DEPTH)
    assert [short[k] for k in (-2, -1, 0, 1, 2)] == [policy[k] for k in (-2, -1, 0, 1, 2)]
    assert q[2][OPEN_RIGHT] > q[2][LISTEN] + 3  # a clear margin at the depth we search


def _pomcp(seed, sims=3000):
    return POMCP(discount=DISCOUNT, max_depth=DEPTH, exploration_const=110, sims=sims, seed=seed,
                 min_particles=500)


TWO_GROWLS = 1 / (1 + (NOISE / (1 - NOISE)) ** 2)  # P(left) after two growls from the left


def _pomdp_py_pomcp(seed, p_left, sims=3000):
    pomdp_py = pytest.importorskip("pomdp_py")
    from pomdp_py.problems.tiger.tiger_problem import TigerAction, TigerState, make_tiger

    class ListenRollout(pomdp_py.RolloutPolicy):
        def rollout(self, state, history=None):
            return TigerAction(LISTEN)

        def get_all_actions(self, state=None, history=None):
            return [TigerAction(a) for a in ACTIONS]

    random.seed(seed)
    tiger = make_tiger(noise=NOISE, init_state=LEFT)
    hist = pomdp_py.Histogram({TigerState(LEFT): p_left, TigerState(RIGHT): 1 - p_left})
    tiger.agent.set_belief(pomdp_py.Particles.from_histogram(hist, num_particles=1000), prior=True)
    # pomdp-py simulates depths 0..max_depth inclusive; ours stops before max_depth
    planner = pomdp_py.POMCP(max_depth=DEPTH - 1, discount_factor=DISCOUNT, num_sims=sims,
                             exploration_const=110, rollout_policy=ListenRollout())
    action = planner.plan(tiger.agent)
    return action.name, {a.name: tiger.agent.tree[a].value for a in tiger.agent.tree.children}


def _our_pomcp(seed, p_left, sims=3000):
    agent, planner = tiger_agent(p_left, seed=seed, fixed=LISTEN), _pomcp(seed, sims)
    action = planner.plan(agent)
    return action, {a: s.value for a, s in planner.action_stats().items()}


@pytest.mark.parametrize("p_left", [0.5, TWO_GROWLS])
def test_pomcp_agrees_with_pomdp_py(p_left):
    """Same budget, depth, c = R_hi - R_lo and listening rollouts; four seeds each.

    Both listen first. After two growls from the left both have learnt that opening the
    right door is far better than the left, though at this budget neither reliably
    prefers it to listening once more: values are averages over UCB's exploration, and
    the subtree after a reset keeps exploring door-openings at an even belief (the
    exact 4-step optimum opens; DESPOT, which backs up maxima, finds it below).
    """
    seeds = range(4)
    ours = [_our_pomcp(s, p_left) for s in seeds]
    theirs = [_pomdp_py_pomcp(s, p_left) for s in seeds]
    if p_left == 0.5:
        assert [a for a, _ in ours] == [a for a, _ in theirs] == [LISTEN] * len(seeds)
    for values in (ours, theirs):
        for _, v in values:
            if p_left == 0.5:
                assert v[LISTEN] > max(v[OPEN_LEFT], v[OPEN_RIGHT]) + 20
            else:
                assert v[OPEN_RIGHT] > v[OPEN_LEFT] + 30
    # Values are compared where both searches spend their simulations; a door UCB rarely
    # opens (both doors at an even belief, the tiger's door after two growls) has a
    # mean over a handful of visits, too noisy to compare on four seeds.
    compared = [LISTEN] if p_left == 0.5 else [LISTEN, OPEN_RIGHT]
    for action in compared:
        mine = [v[action] for _, v in ours]
        ref = [v[action] for _, v in theirs]
        noise = 3 * math.sqrt((_var(mine) + _var(ref)) / len(seeds)) + 1.0
        assert abs(_mean(mine) - _mean(ref)) < noise, (action, mine, ref)


def _mean(xs):
    return sum(xs) / len(xs)


def _var(xs):
    m = _mean(xs)
    return sum((x - m) ** 2 for x in xs) / (len(xs) - 1)


def test_pomcp_belief_follows_the_growls_and_reinvigorates():
    agent, planner = tiger_agent(), _pomcp(0, sims=300)
    planner.plan(agent)
    planner.update(agent, LISTEN, LEFT)
    assert len(agent.belief) >= 500  # topped up from the ~100 particles the tree kept
    assert agent.belief.probability(lambda s: s == LEFT) == pytest.approx(0.85, abs=0.06)
    planner.plan(agent)
    planner.update(agent, LISTEN, LEFT)
    assert agent.belief.probability(lambda s: s == LEFT) == pytest.approx(0.97, abs=0.03)
    assert agent.history == [(LISTEN, LEFT), (LISTEN, LEFT)]


def test_pomcp_rejects_missing_budget_and_impossible_observations():
    with pytest.raises(ValueError, match="budget"):
        POMCP(exploration_const=1.0)
    agent, planner = tiger_agent(), _pomcp(0, sims=50)
    planner.plan(agent)
    with pytest.raises(ValueError, match="particle deprivation"):
        planner.update(agent, LISTEN, "tiger-upstairs")


def _despot(seed, trials=100, scenarios=300):
    def upper(state, steps):
        return 10 * (1 - DISCOUNT**steps) / (1 - DISCOUNT)

    return DESPOT(upper, scenarios=scenarios, discount=DISCOUNT, max_depth=DEPTH, trials=trials,
                  seed=seed, pruning_constant=0.0)


@pytest.mark.parametrize("p_left", [0.5, 0.85, 0.15, TWO_GROWLS, 1 - TWO_GROWLS])
def test_despot_reaches_the_exact_policy(p_left):
    exact, _, _ = exact_tiger(horizon=DEPTH)
    lead = round(math.log(p_left / (1 - p_left)) / math.log((1 - NOISE) / NOISE))
    for seed in range(3):
        agent = tiger_agent(p_left, n=2000, seed=seed, fixed=LISTEN)
        assert _despot(seed).plan(agent) == exact[lead]


def test_despot_value_matches_the_exact_finite_horizon_value():
    _, v, _ = exact_tiger(horizon=DEPTH)
    for seed in range(3):
        planner = _despot(seed, trials=500, scenarios=500)
        planner.plan(tiger_agent(seed=seed, fixed=LISTEN))
        lower, upper = planner.root.lower, planner.root.upper
        assert lower <= upper + 1e-9
        assert upper - lower < 1e-3  # the search closed the gap: it solved the sampled tree
        # the optimum of a tree over 500 sampled scenarios is biased upwards (measured
        # 1.9-2.9 over eight seeds against the exact 1.80): the overfitting lambda counters
        assert v[0] - 0.5 < lower < v[0] + 1.5


def test_despot_update_filters_the_belief():
    agent, planner = tiger_agent(fixed=LISTEN), _despot(0, trials=20, scenarios=100)
    planner.plan(agent)
    planner.update(agent, LISTEN, LEFT)
    assert agent.belief.probability(lambda s: s == LEFT) == pytest.approx(0.85, abs=0.05)
    with pytest.raises(ValueError, match="budget"):
        DESPOT(lambda s, k: 0.0)
