"""The plug-in registries: decorators, names, and entry points of installed distributions."""

from __future__ import annotations

import sys

import pytest

from nesy_maniskill.perception import Translator, make_translator
from nesy_maniskill.perception.registry import translator_description, translator_settings
from nesy_maniskill.plugins import PluginError
from nesy_maniskill.policies import (
    Decision,
    Policy,
    available_policies,
    make_policy,
    register_policy,
)

POLICY_GROUP = "nesy_maniskill.policies"
TRANSLATOR_GROUP = "nesy_maniskill.translators"

WAIT_POLICY = '''
from nesy_maniskill.policies import Decision, Policy, register_policy

@register_policy("ep-wait")
class Wait(Policy):
    def __init__(self, patience: int = 1) -> None:
        self.patience = patience

    def reset(self, objects, goal, seed) -> None:
        pass

    def act(self, belief, last=None) -> Decision:
        return Decision(None, "waited")
'''


class _Stop(Policy):
    def reset(self, objects, goal, seed) -> None:
        pass

    def act(self, belief, last=None) -> Decision:
        return Decision(None, "stop")


def test_the_decorator_registers_names_the_class_and_refuses_duplicates():
    @register_policy("test-stop-registry")
    class Stop(_Stop):
        pass

    assert Stop.name == "test-stop-registry" and "test-stop-registry" in available_policies()
    assert isinstance(make_policy("test-stop-registry"), Stop)
    with pytest.raises(ValueError, match="'test-stop-registry' is already registered"):
        register_policy("test-stop-registry")(_Stop)
    with pytest.raises(ValueError, match="'nesy' is already registered"):
        register_policy("nesy")(_Stop)

    @register_policy("test-stop-registry", replace=True)
    class Again(_Stop):
        pass

    assert isinstance(make_policy("test-stop-registry"), Again)


@pytest.mark.parametrize("bad", ["", "Nesy", "two words", "-lead", "a.b", 3])
def test_bad_names_are_refused_with_the_rule(bad):
    with pytest.raises(ValueError, match=r"policy names must match \[a-z0-9\]"):
        register_policy(bad)


def test_only_policy_classes_register():
    with pytest.raises(TypeError, match="must be a Policy subclass"):
        register_policy("test-not-a-policy")(object)
    with pytest.raises(TypeError, match="must be a Policy subclass"):
        register_policy("test-not-a-policy")(lambda: _Stop())


def test_an_entry_point_policy_loads_on_first_lookup(install_dist):
    install_dist("waitpkg", {"waitpkg/__init__.py": WAIT_POLICY}, {POLICY_GROUP: {"ep-wait": "waitpkg:Wait"}})
    assert "waitpkg" not in sys.modules  # nothing imported before someone asks
    policy = make_policy("ep-wait", patience=3)
    assert "waitpkg" in sys.modules and type(policy).__module__ == "waitpkg"
    assert policy.name == "ep-wait" and policy.patience == 3
    assert "ep-wait" in available_policies()


def test_listing_loads_every_entry_point(install_dist):
    install_dist("listpkg", {"listpkg.py": WAIT_POLICY.replace("ep-wait", "ep-listed")},
                 {POLICY_GROUP: {"ep-listed": "listpkg:Wait"}})
    assert "listpkg" not in sys.modules
    assert {"ep-listed", "nesy", "pomcp"} <= set(available_policies())
    assert "listpkg" in sys.modules


def test_a_broken_entry_point_names_itself_and_its_package(install_dist):
    install_dist("brokenpkg", {"brokenpkg.py": "import not_installed_anywhere\n"},
                 {POLICY_GROUP: {"ep-broken": "brokenpkg:Policy"}})
    with pytest.raises(PluginError, match=(
        r"entry point ep-broken = 'brokenpkg:Policy' \(group nesy_maniskill.policies\) of package "
        r"'brokenpkg' failed to load: ModuleNotFoundError: No module named 'not_installed_anywhere'"
    )):
        make_policy("ep-broken")
    assert isinstance(make_policy("nesy"), Policy)  # other names are looked up without loading it
    with pytest.raises(PluginError, match="ep-broken"):
        available_policies()


def test_an_entry_point_must_register_its_name(install_dist):
    install_dist("barepkg", {"barepkg.py": "class Bare:\n    pass\n"}, {POLICY_GROUP: {"ep-bare": "barepkg:Bare"}})
    with pytest.raises(PluginError, match=r"of package 'barepkg' registered no policy named 'ep-bare'; "
                                          r"decorate its class with @register_policy\('ep-bare'\)"):
        make_policy("ep-bare")


def test_an_entry_point_cannot_take_a_builtin_name(install_dist):
    install_dist("greedypkg", {"greedypkg.py": WAIT_POLICY.replace("ep-wait", "nesy")},
                 {POLICY_GROUP: {"nesy": "greedypkg:Wait"}})
    assert type(make_policy("nesy")).__module__ == "nesy_maniskill.policies.nesy"  # no lookup needed
    with pytest.raises(PluginError, match=r"of package 'greedypkg' failed to load: .*'nesy' is already registered"):
        available_policies()


def test_an_entry_point_translator_is_built_with_checked_settings(install_dist):
    source = '''
    from dataclasses import dataclass

    import numpy as np

    from nesy_maniskill.perception import Translator, register_translator
    from nesy_maniskill.symbolic.atoms import RELATIONS, ProbabilisticSymbolicState


    @dataclass(frozen=True)
    class ConstantConfig:
        p: float = 0.5

        def __post_init__(self):
            if not 0.0 <= self.p <= 1.0:
                raise ValueError(f"p must lie in [0, 1], got {self.p}")


    @register_translator("ep-constant", config=ConstantConfig, description="p everywhere")
    class Constant(Translator):
        reads_simulator = False

        def __init__(self, config):
            self.config = config

        def translate(self, frame):
            n = len(frame.object_names)
            probs = {r: np.full((n,) * r.arity, self.config.p) for r in RELATIONS}
            return ProbabilisticSymbolicState(frame.object_names, probs)
    '''
    install_dist("constpkg", {"constpkg/translator.py": source, "constpkg/__init__.py": ""},
                 {TRANSLATOR_GROUP: {"ep-constant": "constpkg.translator:Constant"}})
    tr = make_translator("ep-constant", p=0.25)
    assert isinstance(tr, Translator) and tr.name == "ep-constant" and tr.config.p == 0.25
    assert translator_settings("ep-constant") == ["p"] and translator_description("ep-constant") == "p everywhere"
    with pytest.raises(ValueError, match=r"unknown setting\(s\) \['q'\] for translator 'ep-constant'; valid: \['p'\]"):
        make_translator("ep-constant", q=0.1)
    with pytest.raises(ValueError, match=r"p must lie in \[0, 1\]"):
        make_translator("ep-constant", p=2.0)


def test_a_broken_translator_entry_point_names_itself(install_dist):
    install_dist("badtr", {"badtr.py": "raise RuntimeError('weights missing')\n"},
                 {TRANSLATOR_GROUP: {"ep-badtr": "badtr:T"}})
    with pytest.raises(PluginError, match=r"entry point ep-badtr = 'badtr:T' \(group nesy_maniskill.translators\) "
                                          r"of package 'badtr' failed to load: RuntimeError: weights missing"):
        make_translator("ep-badtr")
    with pytest.raises(ValueError, match=r"unknown translator 'ep-none'; valid choices: \[.*'ep-badtr'.*'geometric'"):
        make_translator("ep-none")  # a typo is reported as one, even beside a broken plug-in
