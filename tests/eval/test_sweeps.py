"""A run's sweep axes read off hand-written stored protocols."""

from episode_fns import stored_protocol

from nesy_maniskill.eval.sweeps import sweep_axis, sweep_groups

TUNING = stored_protocol([
    {"name": "nesy", "label": "paper-tau0.73", "settings": {"tau_plan": 0.73, "belief_memory": 0.0}},
    *({"name": "nesy", "label": f"mem-tau{t}", "settings": {"tau_plan": t, "belief_memory": 0.5}} for t in (0.55, 0.65, 0.73, 0.8)),
    {"name": "nesy", "label": "mem-tau0.73-r1", "settings": {"tau_plan": 0.73, "belief_memory": 0.5, "max_retries": 1}},
    {"name": "nesy-noinfo", "label": "noinfo", "settings": {"tau_plan": 0.7}},
])


def test_sweep_groups_hold_entries_identical_apart_from_the_setting():
    groups = {g.name: g for g in sweep_groups(TUNING, "tau_plan")}
    assert set(groups) == {"nesy (belief_memory=0.0, max_retries unset)", "nesy (belief_memory=0.5, max_retries unset)",
                           "nesy (belief_memory=0.5, max_retries=1)", "nesy-noinfo"}
    sweep = groups["nesy (belief_memory=0.5, max_retries unset)"]
    assert sweep.values == {"mem-tau0.55": 0.55, "mem-tau0.65": 0.65, "mem-tau0.73": 0.73, "mem-tau0.8": 0.8}
    assert sweep.settings == {"belief_memory": 0.5} and sweep.setting == "tau_plan" and sweep.distinct() == 4


def test_the_axis_is_the_setting_varied_over_most_entries_whatever_its_name():
    setting, groups = sweep_axis(TUNING, min_values=2)
    assert setting == "tau_plan" and [g.name for g in groups] == ["nesy (belief_memory=0.5, max_retries unset)"]
    # belief_memory varies too (paper-tau0.73 against mem-tau0.73), over two entries only
    assert [g.values for g in sweep_groups(TUNING, "belief_memory") if g.distinct() >= 2] == [
        {"paper-tau0.73": 0.0, "mem-tau0.73": 0.5}]
    budget = stored_protocol([
        *({"name": "nesy", "label": f"b{n}", "settings": {"max_retries": n, "tau_plan": 0.7}} for n in (1, 3, 6)),
        {"name": "nesy", "label": "t0.9", "settings": {"max_retries": 3, "tau_plan": 0.9}},
        {"name": "nesy", "label": "noinfo", "settings": {"max_retries": 3, "tau_plan": 0.7, "info_gathering": False}},
    ])
    setting, (group,) = sweep_axis(budget, min_values=3)
    assert setting == "max_retries" and group.values == {"b1": 1.0, "b3": 3.0, "b6": 6.0}
    assert sweep_axis(budget, min_values=2)[0] == "max_retries"  # three entries against tau_plan's two


def test_equal_axes_go_by_the_protocols_order_and_only_numbers_are_swept():
    despot = stored_protocol([
        {"name": "despot", "label": "l0.01-d30", "settings": {"max_depth": 30, "pruning_constant": 0.01}},
        {"name": "despot", "label": "l0.1-d30", "settings": {"max_depth": 30, "pruning_constant": 0.1}},
        {"name": "despot", "label": "l0.01-d15", "settings": {"max_depth": 15, "pruning_constant": 0.01}},
        {"name": "despot", "label": "fn", "settings": {"max_depth": 30, "pruning_constant": 0.01,
                                                       "model": {"on_false_negative": 0.01}}},
    ])
    setting, (group,) = sweep_axis(despot, min_values=2)
    assert setting == "max_depth" and group.values == {"l0.01-d30": 30.0, "l0.01-d15": 15.0}
    assert sweep_axis(despot, min_values=3) is None
    flags = stored_protocol([{"name": "nesy", "label": f"m{m}", "settings": {"monitor": m}} for m in (True, False)])
    assert sweep_axis(flags, min_values=2) is None and sweep_axis(None, min_values=2) is None
