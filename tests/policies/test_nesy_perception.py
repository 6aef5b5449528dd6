"""The NeSy policy on beliefs from the real perception wrapper with the `noisy` translator."""

import gymnasium as gym
import pytest

import nesy_maniskill  # noqa: F401
from nesy_maniskill.perception import SymbolicPerceptionWrapper, make_translator
from nesy_maniskill.policies import make_policy


@pytest.fixture(scope="module")
def wrapped():
    env = gym.make("NeSySimpleStack-v1", obs_mode="none", object_set="primitive", num_objects=3)
    yield env
    env.close()


def belief_from(env, **noise):
    wrapper = SymbolicPerceptionWrapper(env, translator=make_translator("noisy", **noise), refine_with_mrf=False)
    obs, _ = wrapper.reset(seed=4)
    return wrapper.base_env, obs["symbolic"]


def test_uncertain_critical_on_gets_a_look_closer_from_nesy_only(wrapped):
    # Weak evidence (|logit| = 0.5 -> p ~ 0.62 < tau = 0.7): the goal's On atoms are uncertain.
    base, belief = belief_from(wrapped, confidence=0.5, logit_std=0.0, flip_prob=0.0, seed=0)
    assert any(a.relation.value == "On" and set(a.args) & {x for g in base.goal for x in g.args}
               for a in belief.uncertain(0.7))
    nesy = make_policy("nesy")
    nesy.reset(base.object_names, base.goal, 0)
    d = nesy.act(belief)
    assert d.action is not None and d.action.kind.value == "look_closer", d.reason
    noinfo = make_policy("nesy-noinfo")
    noinfo.reset(base.object_names, base.goal, 0)
    d = noinfo.act(belief)
    assert d.action is None or not d.action.kind.informative


def test_oracle_perception_never_triggers_information_gathering(wrapped):
    wrapper = SymbolicPerceptionWrapper(wrapped, translator="oracle", refine_with_mrf=False)
    obs, _ = wrapper.reset(seed=4)
    base = wrapper.base_env
    policy = make_policy("oracle")
    policy.reset(base.object_names, base.goal, 0)
    d = policy.act(obs["symbolic"])
    assert d.action is not None and not d.action.kind.informative
