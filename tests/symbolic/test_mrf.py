import json

import numpy as np
import pytest

from nesy_maniskill.symbolic.atoms import (
    RELATIONS,
    Clear,
    CloseTo,
    On,
    ProbabilisticSymbolicState,
    Relation,
    SymbolicState,
    Touching,
)
from nesy_maniskill.symbolic.mrf import (
    BPConfig,
    MRFWeights,
    PairwiseMRF,
    build_mrf,
    loopy_bp,
    refine,
)
from nesy_maniskill.symbolic.mrf_measures import conditional_entropies, exact_inference

TIGHT = BPConfig(damping=0.0, tol=1e-12, max_iters=500)


def random_graph(rng, n, edges):
    """A hand-made MRF with random evidence and random (arbitrary) pairwise tables."""
    edges = np.asarray(edges)
    return PairwiseMRF(
        unary=rng.normal(0, 1.5, n),
        edges=edges,
        tables=rng.normal(0, 1.5, (len(edges), 2, 2)),
    )


TREES = {
    "chain": (6, [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5)]),
    "star": (6, [(0, 1), (0, 2), (0, 3), (0, 4), (0, 5)]),
    "branching": (8, [(0, 1), (1, 2), (1, 3), (3, 4), (3, 5), (0, 6), (6, 7)]),
}


@pytest.mark.parametrize("name", sorted(TREES))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bp_is_exact_on_trees(name, seed):
    n, edges = TREES[name]
    mrf = random_graph(np.random.default_rng(seed), n, edges)
    bp, ex = loopy_bp(mrf, TIGHT), exact_inference(mrf)
    assert bp.report.converged
    np.testing.assert_allclose(bp.marginals, ex.marginals, atol=1e-6)
    np.testing.assert_allclose(bp.pairwise, ex.pairwise, atol=1e-6)
    np.testing.assert_allclose(conditional_entropies(mrf, bp), ex.conditional_entropies, atol=1e-6)


def test_damping_reaches_the_same_fixed_point_on_a_tree():
    n, edges = TREES["branching"]
    mrf = random_graph(np.random.default_rng(5), n, edges)
    damped = loopy_bp(mrf, BPConfig(damping=0.7, tol=1e-12, max_iters=2000))
    assert damped.report.converged
    np.testing.assert_allclose(damped.marginals, exact_inference(mrf).marginals, atol=1e-6)


@pytest.mark.parametrize("seed", range(5))
def test_bp_is_close_on_small_loops(seed):
    rng = np.random.default_rng(seed)
    mrf = random_graph(rng, 5, [(0, 1), (1, 2), (2, 3), (3, 4), (4, 0), (0, 2)])
    bp = loopy_bp(mrf, BPConfig(tol=1e-10, max_iters=2000))
    assert bp.report.converged
    assert np.max(np.abs(bp.marginals - exact_inference(mrf).marginals)) < 0.05


@pytest.mark.parametrize("seed", range(5))
def test_bp_is_close_on_a_two_object_belief(seed, random_belief):
    # 8 atoms; On(a,b), On(b,a), Touching(a,b) and the LeftOf pair form loops
    mrf = build_mrf(random_belief(2, np.random.default_rng(seed)))
    assert mrf.n_vars == 8
    bp, ex = loopy_bp(mrf, BPConfig(tol=1e-10, max_iters=2000)), exact_inference(mrf)
    assert np.max(np.abs(bp.marginals - ex.marginals)) < 0.05
    assert np.max(np.abs(conditional_entropies(mrf, bp) - ex.conditional_entropies)) < 0.1


def test_energy_is_negative_log_of_unnormalised_probability():
    mrf = PairwiseMRF(
        unary=np.array([np.log(0.8 / 0.2), 0.0]), edges=[(0, 1)], tables=[[[0, 0], [0, -2.0]]]
    )
    # x = (1, 1): -log 0.8 - log 0.5 + 2
    assert mrf.energy(np.array([1, 1])) == pytest.approx(-np.log(0.8) - np.log(0.5) + 2.0)
    assert mrf.energy(np.array([1, 0])) == pytest.approx(-np.log(0.8) - np.log(0.5))
    assert mrf.violations(np.array([[1, 1], [1, 0]])).tolist() == [1, 0]
    ex = exact_inference(mrf)
    x = np.array([[0, 0], [1, 0], [0, 1], [1, 1]], dtype=bool)
    p = np.exp(-mrf.energy(x) - ex.log_partition)
    assert p.sum() == pytest.approx(1.0)
    assert ex.marginals[0] == pytest.approx(p[1] + p[3])
    assert ex.map_assignment.tolist() == [True, False]


def test_layout_for_ten_objects():
    objects = tuple(f"o{i}" for i in range(10))
    belief = ProbabilisticSymbolicState.from_state(SymbolicState.from_atoms(objects, []), 0.9, 0.1)
    mrf = build_mrf(belief)
    # Clear 10, On 90, LeftOf 90, CloseTo 45, Touching 45 (symmetric pairs merged)
    assert mrf.n_vars == 280
    counts = {name: int(np.sum(mrf.edge_family == k)) for k, name in enumerate(mrf.family_names)}
    assert counts == {
        "clear_exclusion": 90,
        "on_touching": 90,
        "on_antisymmetry": 45,
        "single_support": 360,
        "left_of_antisymmetry": 45,
        "on_left_of_exclusion": 180,
    }
    layout = mrf.layout
    assert layout.variable(Touching("o1", "o2")) == layout.variable(Touching("o2", "o1"))
    assert layout.variable(On("o1", "o2")) != layout.variable(On("o2", "o1"))
    assert layout.atom(layout.variable(On("o3", "o7"))) == On("o3", "o7")
    assert mrf.degree()[layout.variable(On("o0", "o1"))] == 13
    assert mrf.degree()[layout.variable(CloseTo("o0", "o1"))] == 0
    assert len(layout.variables_of([Relation.CLEAR, Relation.ON])) == 100


def test_zero_weight_drops_a_family(make_belief):
    belief = make_belief(("a", "b", "c"), default=0.3)
    full = build_mrf(belief)
    no_support = build_mrf(belief, MRFWeights(single_support=0.0))
    k = full.family_names.index("single_support")
    assert no_support.n_edges == full.n_edges - int(np.sum(full.edge_family == k))
    assert not np.any(no_support.edge_family == k)


def test_refine_resolves_on_versus_clear(make_belief):
    belief = make_belief(
        ("a", "b"),
        {On("a", "b"): 0.95, Clear("b"): 0.7, Clear("a"): 0.9, Touching("a", "b"): 0.4},
        default=0.05,
    )
    refined, report = refine(belief)
    assert 0.5 < refined[On("a", "b")] < 0.95  # still believed, dented by two conflicts
    assert refined[Clear("b")] < 0.5  # excluded by the confident On
    assert refined[Touching("a", "b")] > 0.5  # implied by On
    assert refined[Touching("b", "a")] == refined[Touching("a", "b")]
    assert report.converged and report.iterations < BPConfig().max_iters
    assert report.violations_before == 2 and report.violations_after == 0
    assert report.energy_decrease > 0
    assert report.energy_before == pytest.approx(report.energy_after + report.energy_decrease)


def test_unconstrained_atoms_keep_their_probability(make_belief):
    belief = make_belief(("a", "b", "c"), {CloseTo("a", "b"): 0.0, CloseTo("b", "c"): 0.37}, 0.2)
    refined, _ = refine(belief)
    np.testing.assert_array_equal(refined.probs[Relation.CLOSE_TO], belief.probs[Relation.CLOSE_TO])
    for rel in RELATIONS:
        if rel.arity == 2:
            assert np.all(np.diag(refined.probs[rel]) == 0)


def test_non_convergence_is_reported(random_belief):
    mrf = build_mrf(random_belief(6, np.random.default_rng(0)))
    result = loopy_bp(mrf, BPConfig(max_iters=1))
    assert result.report.iterations == 1 and not result.report.converged
    assert result.report.max_delta > BPConfig().tol


def test_capped_neighbourhoods_overstate_entropy():
    rng = np.random.default_rng(3)
    mrf = random_graph(rng, 6, TREES["star"][1])
    bp = loopy_bp(mrf, TIGHT)
    full, capped = conditional_entropies(mrf, bp), conditional_entropies(mrf, bp, max_neighbours=2)
    assert capped[0] > full[0] + 1e-6  # the hub has 5 neighbours and lost 3
    np.testing.assert_allclose(capped[1:], full[1:])  # leaves have one neighbour


def test_isolated_variable_entropy_is_its_binary_entropy():
    mrf = PairwiseMRF(
        unary=np.array([0.0, np.log(3.0)]), edges=np.zeros((0, 2)), tables=np.zeros((0, 2, 2))
    )
    bp = loopy_bp(mrf)
    assert bp.report.converged and bp.report.iterations == 0
    h = conditional_entropies(mrf, bp)
    p = 0.75
    assert h[0] == pytest.approx(1.0)
    assert h[1] == pytest.approx(-(p * np.log2(p) + (1 - p) * np.log2(1 - p)))


def test_weights_round_trip_through_json():
    w = MRFWeights(on_touching=1.5, single_support=0.0)
    assert MRFWeights.from_dict(json.loads(json.dumps(w.to_dict()))) == w


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: MRFWeights(on_touching=-1.0), "on_touching"),
        (lambda: MRFWeights.from_dict({"exclusion": 1.0}), "valid"),
        (lambda: BPConfig(damping=1.0), "damping"),
        (lambda: BPConfig(max_iters=0), "max_iters"),
        (lambda: BPConfig(eps=0.0), "eps"),
        (lambda: PairwiseMRF(np.zeros(2), [(0, 0)], np.zeros((1, 2, 2))), "distinct"),
        (lambda: PairwiseMRF(np.zeros(2), [(0, 2)], np.zeros((1, 2, 2))), r"\[0, 2\)"),
        (lambda: PairwiseMRF(np.zeros(2), [(0, 1)], np.zeros((2, 2))), "tables"),
        (lambda: PairwiseMRF(np.zeros(2), [(0, 1), (1, 0)], np.zeros((2, 2, 2))), "one factor"),
        (lambda: PairwiseMRF(np.array([np.inf, 0.0]), [(0, 1)], np.zeros((1, 2, 2))), "unary"),
        (
            lambda: exact_inference(
                PairwiseMRF(np.zeros(21), np.zeros((0, 2)), np.zeros((0, 2, 2)))
            ),
            "max_vars",
        ),
    ],
)
def test_bad_inputs_raise(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_bad_assignments_and_results_raise():
    n, edges = TREES["chain"]
    mrf = random_graph(np.random.default_rng(0), n, edges)
    with pytest.raises(ValueError, match="6 variables"):
        mrf.energy(np.zeros(5))
    other = loopy_bp(random_graph(np.random.default_rng(0), 3, [(0, 1)]))
    with pytest.raises(ValueError, match="shapes differ"):
        conditional_entropies(mrf, other)
    with pytest.raises(ValueError, match="max_neighbours"):
        conditional_entropies(mrf, loopy_bp(mrf), max_neighbours=30)
    with pytest.raises(ValueError, match="no atom layout"):
        mrf.to_belief(np.zeros(n), None)
