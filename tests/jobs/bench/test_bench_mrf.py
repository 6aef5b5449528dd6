import json

import numpy as np

from nesy_maniskill.jobs.bench.mrf import main, noisy_belief, tower_scene
from nesy_maniskill.symbolic.atoms import Relation
from nesy_maniskill.symbolic.predicates import relation_matrices


def test_tower_scene_stacks_blocks():
    lo, hi = tower_scene(5, np.random.default_rng(0))
    on = relation_matrices(lo, hi)[Relation.ON]
    on_table = np.isclose(lo[:, 2], 0.0)
    # every block is on the table or on exactly one other block
    assert np.all(on.sum(axis=1) + on_table == 1)


def test_noisy_belief_is_well_formed():
    belief = noisy_belief(6, np.random.default_rng(1))
    assert belief.objects == tuple(f"o{i}" for i in range(6))
    touching = belief.probs[Relation.TOUCHING]
    np.testing.assert_array_equal(touching, touching.T)
    assert np.all(np.diag(touching) == 0)
    off = ~np.eye(6, dtype=bool)
    assert np.all((touching[off] > 0) & (touching[off] < 1))


def test_main_prints_and_writes_json(tmp_path, capsys):
    out = tmp_path / "mrf.json"
    assert main(["--objects", "2", "3", "--repeats", "1", "--json", str(out)]) == 0
    assert "bp_ms" in capsys.readouterr().out
    data = json.loads(out.read_text())
    assert [r["objects"] for r in data["rows"]] == [2, 3]
    assert data["rows"][1]["variables"] == 3 + 6 + 6 + 3 + 3
    assert all(r["bp_ms"] > 0 and r["converged"] for r in data["rows"])
