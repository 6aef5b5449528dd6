"""The baseline policies ``ltn``, ``predinet``, ``ns-vqa``: named like any policy, each
implying its own translator, planned like ``symbolic-threshold``, without the MRF."""

from pathlib import Path

import numpy as np
import pytest

from nesy_maniskill.eval.protocol import Protocol
from nesy_maniskill.eval.protocol_parts import ProtocolError
from nesy_maniskill.eval.runner import perception_of
from nesy_maniskill.policies import available_policies, load_policy_config, make_policy
from nesy_maniskill.policies.nesy import ThresholdPolicy
from nesy_maniskill.symbolic import (
    ObjectEstimate,
    On,
    ProbabilisticSymbolicState,
    Relation,
    SymbolicState,
)

ROOT = Path(__file__).resolve().parents[2]
BASELINES = ("ltn", "predinet", "ns-vqa")
OBJS = ("a", "b", "c")


def _belief() -> ProbabilisticSymbolicState:
    state = SymbolicState.from_atoms(OBJS, [On("c", "a")])
    base = ProbabilisticSymbolicState.from_state(state, p_true=1.0, p_false=0.0)
    probs = {r: np.array(v, copy=True) for r, v in base.probs.items()}
    probs[Relation.ON][1, 2] = probs[Relation.ON][2, 1] = 0.5  # b unseen-like: 0.5 is not true
    est = {o: ObjectEstimate(o, (0.0, 0.1 * i, 0.03), (0.05, 0.05, 0.05), 0.0, 1.0) for i, o in enumerate(OBJS)}
    return ProbabilisticSymbolicState(OBJS, probs, est)


@pytest.mark.parametrize("name", BASELINES)
def test_each_baseline_is_a_threshold_policy_on_its_own_translator(name):
    assert name in available_policies()
    policy = make_policy(name, **load_policy_config(ROOT / "policies" / f"{name}.yaml"))
    assert isinstance(policy, ThresholdPolicy) and policy.name == name
    assert policy.translator == name and policy.refine_with_mrf is False
    assert policy.config.tau_plan == 0.5 and not policy.config.info_gathering
    assert perception_of(policy, "rgbd") == name  # whatever the protocol's translator


def test_other_policies_keep_the_protocol_translator():
    assert perception_of(make_policy("nesy"), "rgbd") == "rgbd"
    assert perception_of(make_policy("oracle"), "rgbd") == "oracle"
    assert make_policy("symbolic-threshold").refine_with_mrf is True


@pytest.mark.parametrize("name", BASELINES)
def test_baselines_decide_as_symbolic_threshold_does(name):
    goal = (On("a", "b"),)
    ours, reference = make_policy(name), make_policy("symbolic-threshold")
    for p in (ours, reference):
        p.reset(OBJS, goal, 0)
    a, b = ours.act(_belief()), reference.act(_belief())
    assert a.action == b.action and a.plan == b.plan and a.action is not None
    assert not a.action.kind.informative


def test_a_protocol_lists_them_and_fails_early_without_a_checkpoint(tmp_path, monkeypatch):
    from nesy_maniskill.perception.baselines import translator

    monkeypatch.setattr(translator, "CHECKPOINTS", tmp_path)  # no shipped ltn.pt there
    protocol = Protocol.from_dict({
        "name": "baselines", "tasks": ["simple_stack"], "robots": ["panda"], "trials": 1,
        "policies": [{"name": "ltn", "config": "policies/ltn.yaml"}, "symbolic-threshold"],
        "translator": "rgbd",
    }, base_dir=ROOT)
    assert protocol.labels() == ["ltn", "symbolic-threshold"]
    with pytest.raises(ProtocolError, match=r"translator 'ltn'.*train --model ltn"):
        protocol.check_runnable()


def test_the_report_header_names_their_own_translators():
    from nesy_maniskill.eval.report import _own_translators

    def stored(*policies):
        return Protocol.from_stored({"name": "x", "tasks": ["simple_stack"], "robots": ["panda"], "trials": 1,
                                     "policies": list(policies)})

    protocol = stored({"name": "nesy", "label": "nesy"}, {"name": "ltn", "label": "ltn"},
                      {"name": "ns-vqa", "label": "nsvqa-b"}, {"name": "gone-plugin", "label": "gone"})
    assert _own_translators(protocol) == "; own translators: ltn on ltn (sensor-only), nsvqa-b on ns-vqa (sensor-only)"
    assert _own_translators(stored({"name": "nesy", "label": "nesy"})) == ""
