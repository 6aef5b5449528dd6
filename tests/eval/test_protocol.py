from pathlib import Path

import pytest
import yaml
from episode_fns import make_protocol

from nesy_maniskill.eval.protocol import Protocol
from nesy_maniskill.eval.protocol_parts import ProtocolError, registered_policies
from nesy_maniskill.policies import available_policies

ROOT = Path(__file__).resolve().parents[2]


def test_shipped_protocols_load():
    smoke = Protocol.load(ROOT / "eval" / "smoke.yaml")
    assert smoke.tasks == ("simple_stack",) and smoke.robots == ("panda",)
    assert smoke.labels() == ["nesy", "nesy-noinfo", "symbolic-threshold", "oracle"]
    assert dict(smoke.policies[0].settings)["tau_plan"] == 0.73  # read from policies/nesy.yaml (code: 0.7)
    smoke.check_runnable()

    paper = Protocol.load(ROOT / "eval" / "paper.yaml")
    assert paper.tasks == ("simple_stack", "deep_stack", "clear_stack") and paper.robots == ("panda", "ur5")
    assert set(paper.labels()) == {"nesy", "nesy-noinfo", "symbolic-threshold", "oracle", "pomcp", "despot"}
    assert len(paper.episodes()) == 3 * 2 * 6 * 50

    paper.check_runnable()

    complex_stack = Protocol.load(ROOT / "eval" / "ycb_complex.yaml")
    spec = complex_stack.episodes()[0]
    assert (spec.task, spec.env.task) == ("complex_stack", "simple_stack")
    assert (spec.env.object_set, spec.env.num_objects, spec.env.goal_template) == ("ycb", 5, "On(A,B), On(C,D)")


@pytest.mark.parametrize("path", sorted((ROOT / "eval").glob("*.yaml")), ids=lambda p: p.name)
def test_every_shipped_protocol_loads_and_can_run(path):
    protocol = Protocol.load(path)
    protocol.check_runnable()
    assert protocol.name == path.stem and protocol.episodes()


def test_task_variants_from_a_suite_and_inline(tmp_path):
    (tmp_path / "eval").mkdir()
    (tmp_path / "tasks").mkdir()
    (tmp_path / "tasks" / "s.yaml").write_text(yaml.safe_dump({"name": "s", "tasks": {
        "pairs": {"env": "simple_stack", "num_objects": 6, "goal_template": "On(A,B), On(C,D)"},
        "unused": {"env": "deep_stack"},
    }}))
    path = tmp_path / "eval" / "x.yaml"
    path.write_text(yaml.safe_dump({
        "name": "x", "suite": "tasks/s.yaml", "tasks": ["simple_stack", "pairs", "wide"],
        "task_variants": {"wide": {"env": "clear_stack", "description": "free text"}},
        "robots": ["panda"], "policies": ["nesy"], "trials": 1, "num_objects": [4, 7],
    }))
    p = Protocol.load(path)
    specs = {s.task: s for s in p.episodes()}
    # A variant's own settings win; the protocol-wide ones fill in the rest.
    worlds = {task: spec.env for task, spec in specs.items()}
    assert (worlds["pairs"].task, worlds["pairs"].num_objects, worlds["pairs"].goal_template) == (
        "simple_stack", 6, "On(A,B), On(C,D)")
    assert (worlds["wide"].task, worlds["wide"].num_objects, worlds["wide"].goal_template) == (
        "clear_stack", (4, 7), None)
    assert (worlds["simple_stack"].task, worlds["simple_stack"].num_objects) == ("simple_stack", (4, 7))
    # The run folder's copy inlines only the variants it runs and loads without the suite file.
    assert sorted(p.to_dict()["task_variants"]) == ["pairs", "wide"]
    p.save(tmp_path / "saved.yaml")
    again = Protocol.load(tmp_path / "saved.yaml")
    assert again == p and again.config_hash == p.config_hash
    # A variant's description is for readers only; protocols without variants keep the hash
    # they had before variants existed.
    assert "description" not in p.to_dict()["task_variants"]["wide"]
    assert "task_variants" not in make_protocol().to_dict()


@pytest.mark.parametrize(
    "override,message",
    [
        ({"suite": "tasks/none.yaml"}, "task suite file not found"),
        ({"tasks": ["pairs"]}, r"unknown task 'pairs'; valid choices: \['simple_stack'"),
        ({"task_variants": {"p": {"env": "tall_stack"}}, "tasks": ["p"]},
         r"task 'p': unknown env 'tall_stack'; valid choices: \['simple_stack'"),
        ({"task_variants": {"p": {"env": "simple_stack", "colour": 1}}, "tasks": ["p"]},
         r"task 'p' has unknown key\(s\) \['colour'\]"),
        ({"task_variants": {"p": {"env": "simple_stack", "num_objects": 3, "goal_template": "On(A,B), On(C,D)"}},
          "tasks": ["p"]}, "needs 4 objects, num_objects allows 3"),
        ({"task_variants": {"deep_stack": {"env": "simple_stack"}}, "tasks": ["deep_stack"]},
         "is a registered task's name"),
        ({"task_variants": {"p": "simple_stack"}, "tasks": ["p"]}, "must be a mapping with 'env'"),
    ],
)
def test_bad_task_variants_name_the_problem(override, message):
    with pytest.raises(ProtocolError, match=message):
        make_protocol(**override)


def test_seeds_are_common_to_all_policies(protocol):
    seeds: dict[tuple, set] = {}
    for job in protocol.jobs():
        seeds.setdefault((job.spec.task, job.spec.robot, job.label), set()).add(job.spec.seed)
    assert set(map(frozenset, seeds.values())) == {frozenset({0, 1, 2})}
    shifted = make_protocol(seed_base=100)
    assert shifted.seeds() == [100, 101, 102]
    assert len({job.key for job in protocol.jobs()}) == 2 * 2 * 2 * 3


@pytest.mark.parametrize(
    "override,message",
    [
        ({"tasks": ["tall_stack"]}, r"unknown task 'tall_stack'; valid choices: \['simple_stack'"),
        ({"robots": ["kuka"]}, r"unknown robot 'kuka'; valid choices: \['panda'"),
        ({"policies": ["nesyy"]}, r"unknown policy 'nesyy'; valid choices: .*'nesy'"),
        ({"translator": "magic"}, r"unknown translator 'magic'; valid choices: .*'geometric'"),
        ({"object_set": "lego"}, r"unknown object_set 'lego'; valid choices: \['ycb', 'primitive', 'auto'\]"),
        ({"trials": 0}, "trials must be >= 1, got 0"),
        ({"trials": "many"}, "trials must be an integer"),
        ({"max_actions": 0}, "max_actions must be >= 1"),
        ({"num_objects": 12}, "num_objects=12 is outside the valid range"),
        ({"goal_template": "Above(A,B)"}, "bad goal_template"),
        ({"trails": 3}, r"unknown key\(s\) \['trails'\]"),
        ({"policies": ["nesy", "nesy"]}, "policy labels must be unique"),
        ({"policies": [{"name": "nesy", "colour": "red"}]}, r"unknown key\(s\) \['colour'\]"),
        ({"policies": [{"name": "nesy", "config": "policies/none.yaml"}]}, "policy config file not found"),
        ({"videos": [{"policy": "despot"}]}, "unknown video policy 'despot'"),
        ({"policies": ["pomcpp"]}, r"unknown policy 'pomcpp'; valid choices: .*'pomcp'"),
        ({"tasks": []}, "tasks must be a non-empty list"),
        ({"sensor": "lidar"}, r"unknown sensor 'lidar'; valid choices: \['ideal', 'noisy', 'stereo'\]"),
        ({"domain_randomization": "yes"}, "domain_randomization must be true or false"),
        ({"camera_size": 8}, "camera_size must be >= 32, got 8"),
        ({"sensor_levels": {}}, "sensor_levels must be a non-empty mapping"),
        ({"sensor_levels": {"a@b": {}}}, "sensor level names must be non-empty strings without '@'"),
        ({"sensor_levels": {"far": {"zoom": 2}}}, r"sensor level 'far': unknown key\(s\) \['zoom'\]; valid keys"),
        ({"sensor_levels": {"far": {"sensor": "sonar"}}}, r"unknown sensor 'sonar'; valid choices"),
        ({"sensor_levels": {"far": {"sensor": "noisy"}}, "sensor": "noisy"},
         r"sensor_levels sets the sensor per level: drop the protocol-wide key\(s\) \['sensor'\]"),
    ],
)
def test_validation_errors_name_the_problem(override, message):
    with pytest.raises(ProtocolError, match=message):
        make_protocol(**override)


def test_missing_keys_file_and_malformed_yaml(tmp_path):
    with pytest.raises(ProtocolError, match=r"missing required key\(s\) \['trials'\]"):
        Protocol.from_dict({"name": "x", "tasks": ["simple_stack"], "robots": ["panda"], "policies": ["nesy"]})
    with pytest.raises(ProtocolError, match="protocol file not found"):
        Protocol.load(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\ntasks: [simple_stack\n")
    with pytest.raises(ProtocolError, match="malformed YAML"):
        Protocol.load(bad)
    bad.write_text("- just\n- a list\n")
    with pytest.raises(ProtocolError, match="must be a mapping"):
        Protocol.load(bad)


def test_policy_config_files_and_inline_settings(tmp_path):
    (tmp_path / "eval").mkdir()
    (tmp_path / "policies").mkdir()
    (tmp_path / "policies" / "p.yaml").write_text("tau_plan: 0.8\nmax_retries: 2\n")
    path = tmp_path / "eval" / "x.yaml"
    path.write_text(yaml.safe_dump({
        "name": "x", "tasks": ["simple_stack"], "robots": ["panda"], "trials": 1,
        "policies": [
            {"name": "nesy", "config": "policies/p.yaml"},
            {"name": "nesy", "label": "nesy-tau9", "config": "policies/p.yaml", "settings": {"tau_plan": 0.9}},
        ],
    }))
    p = Protocol.load(path)
    assert [dict(e.settings) for e in p.policies] == [
        {"tau_plan": 0.8, "max_retries": 2}, {"tau_plan": 0.9, "max_retries": 2}]
    assert [j.spec.policy_settings() for j in p.jobs()] == [{"max_retries": 2, "tau_plan": 0.8},
                                                           {"max_retries": 2, "tau_plan": 0.9}]
    assert {j.label for j in p.jobs()} == {"nesy", "nesy-tau9"}
    (tmp_path / "policies" / "p.yaml").write_text("[not, a, mapping]\n")
    with pytest.raises(ProtocolError, match="must be a mapping of settings"):
        Protocol.load(path)


def test_config_hash_and_round_trip(tmp_path, protocol):
    assert make_protocol(workers=4, description="other").config_hash == protocol.config_hash
    assert make_protocol(trials=4).config_hash != protocol.config_hash
    nested = make_protocol(policies=[{"name": "pomcp", "settings": {"model": {"pick_fail": 0.02}, "sims": 7}}])
    for p in (protocol, nested):
        p.save(tmp_path / "saved.yaml")
        again = Protocol.load(tmp_path / "saved.yaml")
        assert again == p and again.config_hash == p.config_hash
    assert nested.to_dict()["policies"][0]["settings"] == {"model": {"pick_fail": 0.02}, "sims": 7}
    assert hash(nested.episodes()[0])  # specs stay hashable with nested settings
    diffs = protocol.differences(make_protocol(trials=5, max_actions=9))
    assert diffs == ["trials: 3 -> 5", "max_actions: 6 -> 9"]


def test_sensor_settings_reach_every_episode_and_the_hash(tmp_path, protocol):
    """Defaults (ideal, no randomization) keep the hash protocols had before sensors existed."""
    assert "sensor" not in protocol.to_dict() and "domain_randomization" not in protocol.to_dict()
    stereo = make_protocol(sensor="stereo", domain_randomization=True)
    assert stereo.config_hash != protocol.config_hash
    assert {(j.spec.env.sensor, j.spec.env.domain_randomization) for j in stereo.jobs()} == {("stereo", True)}
    stereo.save(tmp_path / "stereo.yaml")
    assert Protocol.load(tmp_path / "stereo.yaml") == stereo


def test_sensor_levels_run_every_task_at_each_level(tmp_path, protocol):
    """Each level is a task of its own (task@level), with its own sensor in every spec."""
    assert "camera_size" not in protocol.to_dict() and "sensor_levels" not in protocol.to_dict()
    levels = {"ideal": None, "far": {"sensor": "noisy", "domain_randomization": True, "camera_size": 112}}
    leveled = make_protocol(sensor_levels=levels)
    assert leveled.task_names() == [f"{t}@{lv}" for lv in levels for t in protocol.tasks]
    assert len(leveled.jobs()) == 2 * len(protocol.jobs())
    by_task = {j.spec.task: j.spec for j in leveled.jobs()}
    far = by_task[f"{protocol.tasks[0]}@far"]
    assert (far.env.task, far.env.sensor, far.env.domain_randomization, far.env.camera_size) == (
        protocol.tasks[0], "noisy", True, 112)
    ideal = by_task[f"{protocol.tasks[0]}@ideal"].env
    assert (ideal.sensor, ideal.domain_randomization, ideal.camera_size) == ("ideal", False, 224)
    assert leveled.config_hash != protocol.config_hash
    leveled.save(tmp_path / "levels.yaml")
    assert Protocol.load(tmp_path / "levels.yaml") == leveled
    small = make_protocol(camera_size=112)
    assert {j.spec.env.camera_size for j in small.jobs()} == {112} and small.config_hash != protocol.config_hash


def test_videos_select_episodes():
    p = make_protocol(videos=[{"task": "clear_stack", "policy": "nesy", "trial": 1}, {"robot": "ur5", "trial": 0}])
    chosen = {(j.spec.task, j.spec.robot, j.label, j.trial) for j in p.jobs() if j.record_video}
    assert chosen == {
        ("clear_stack", "panda", "nesy", 1), ("clear_stack", "ur5", "nesy", 1),
        ("simple_stack", "ur5", "nesy", 0), ("simple_stack", "ur5", "symbolic-threshold", 0),
        ("clear_stack", "ur5", "nesy", 0), ("clear_stack", "ur5", "symbolic-threshold", 0),
    }


def test_registered_policies_come_from_the_registry():
    assert registered_policies() == available_policies()
    assert {"nesy", "nesy-noinfo", "symbolic-threshold", "oracle", "pomcp", "despot"} <= set(registered_policies())


def test_nested_policy_settings_reach_the_policy_as_mappings():
    """POMDP configs nest their model settings; the episode must hand them back as a dict."""
    from nesy_maniskill.policies import make_policy

    protocol = Protocol.load(Path(__file__).parents[2] / "eval" / "pomdp_check.yaml")
    spec = next(j.spec for j in protocol.jobs() if j.spec.policy == "pomcp")
    settings = spec.policy_settings()
    assert isinstance(settings["model"], dict)
    policy = make_policy("pomcp", **settings)
    assert policy.config.model.pick_fail == settings["model"]["pick_fail"]


def test_inline_nested_settings_merge_into_the_config_file():
    """One inline model constant changes that constant only; the file's others stay."""
    path = str(ROOT / "policies" / "pomcp.yaml")
    file_model = yaml.safe_load(Path(path).read_text())["model"]
    p = make_protocol(policies=[{"name": "pomcp", "config": path, "settings": {"model": {"on_false_negative": 0.25}}}])
    model = p.to_dict()["policies"][0]["settings"]["model"]
    assert model == {**file_model, "on_false_negative": 0.25}
