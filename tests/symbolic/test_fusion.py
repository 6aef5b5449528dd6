import numpy as np
import pytest

from nesy_maniskill.symbolic.atoms import (
    RELATIONS,
    Clear,
    ObjectEstimate,
    On,
    ProbabilisticSymbolicState,
    Relation,
    SymbolicState,
)
from nesy_maniskill.symbolic.fusion import (
    FusionConfig,
    estimate_distance2,
    fuse,
    fuse_all,
    fuse_estimates,
    observed_objects,
)
from nesy_maniskill.symbolic.labels import atom_entries, truth_arrays
from nesy_maniskill.symbolic.predicates import ground_truth_state
from nesy_maniskill.symbolic.uncertainty import state_uncertainty

OBJ = ("a", "b", "c")


def mean_u(belief):
    u = belief.atom_uncertainty()
    return float(np.mean(np.concatenate([atom_entries(u[r]) for r in RELATIONS])))


def test_two_agreeing_looks_add_their_log_odds(make_belief):
    look = make_belief(OBJ, {On("a", "b"): 0.7, Clear("c"): 0.2}, default=0.5)
    post = fuse(look, look)
    assert post[On("a", "b")] == pytest.approx(0.49 / (0.49 + 0.09))  # odds 7/3 squared
    assert post[Clear("c")] == pytest.approx(0.04 / (0.04 + 0.64))
    assert post[On("b", "a")] == pytest.approx(0.5)  # two shrugs stay a shrug
    assert np.all(np.diag(post.probs[Relation.ON]) == 0)


def test_independent_noisy_looks_lower_uncertainty(make_belief):
    """A translator that reads each atom with logit +-1 plus noise, looked at 1-4 times."""
    rng = np.random.default_rng(0)
    lo = np.array([[0, 0, 0], [0, 0, 0.04], [0.2, 0, 0]], float)
    truth = truth_arrays(ground_truth_state(OBJ, lo, lo + 0.04))

    def look():
        probs = {}
        for rel in RELATIONS:
            z = np.where(truth[rel], 1.0, -1.0) + rng.normal(0, 0.7, truth[rel].shape)
            p = 1 / (1 + np.exp(-z))
            if rel.arity == 2:
                np.fill_diagonal(p, 0.0)
            probs[rel] = p
        return ProbabilisticSymbolicState(OBJ, probs)

    looks = [look() for _ in range(4)]
    us = [mean_u(fuse_all(looks[:k])) for k in range(1, 5)]
    assert all(b < a - 0.02 for a, b in zip(us, us[1:], strict=False))
    errors = []
    for k in (1, 4):
        fused = fuse_all(looks[:k])
        errors.append(
            sum(int(np.sum(atom_entries((fused.probs[r] > 0.5) != truth[r]))) for r in RELATIONS)
        )
    assert errors[1] <= errors[0]
    assert state_uncertainty(fuse_all(looks)) < state_uncertainty(looks[0])


def test_unseen_objects_keep_the_prior(make_belief):
    est = {o: ObjectEstimate(o, (0.0, 0.0, 0.0), (0.04,) * 3) for o in OBJ}
    prior = make_belief(OBJ, {On("a", "b"): 0.6, On("a", "c"): 0.6, Clear("c"): 0.6}, 0.3, est)
    # second look: c hidden (visibility 0), b absent from the observation altogether
    hidden = dict(est, c=ObjectEstimate("c", (1.0, 1.0, 1.0), (0.04,) * 3, visibility=0.0))
    obs = make_belief(("c", "a"), {On("a", "c"): 0.9, Clear("c"): 0.9, Clear("a"): 0.9}, 0.3)
    obs = ProbabilisticSymbolicState(obs.objects, obs.probs, {k: hidden[k] for k in ("a", "c")})
    assert observed_objects(prior, obs).tolist() == [True, False, False]
    post = fuse(prior, obs)
    for atom in (On("a", "b"), On("a", "c"), Clear("c")):
        assert post[atom] == prior[atom]
    assert post[Clear("a")] == pytest.approx(1 / (1 + (0.7 / 0.3) * (0.1 / 0.9)))
    assert post.estimates["c"] == est["c"]  # an unseen look moves nothing


def test_many_looks_are_clipped():
    objs = ("a", "b")
    sure = ProbabilisticSymbolicState.from_state(
        SymbolicState.from_atoms(objs, [On("a", "b")]), 0.999, 0.001
    )
    cfg = FusionConfig(max_logit=5.0)
    post = fuse_all([sure] * 10, cfg)
    assert post[On("a", "b")] == pytest.approx(1 / (1 + np.exp(-5.0)))
    assert post[On("b", "a")] == pytest.approx(1 / (1 + np.exp(5.0)))


def test_base_rate_is_subtracted_once(make_belief):
    prior = make_belief(OBJ, {On("a", "b"): 0.8}, 0.4)
    uninformative = make_belief(OBJ, default=0.3)
    post = fuse(prior, uninformative, FusionConfig(base_rate=0.3))
    for rel in RELATIONS:
        np.testing.assert_allclose(post.probs[rel], prior.probs[rel], atol=1e-12)


def test_estimates_are_visibility_weighted():
    a = ObjectEstimate("o", (0.0, 0.0, 0.0), (0.04, 0.04, 0.04), yaw=0.1, visibility=0.25)
    b = ObjectEstimate("o", (0.4, 0.0, 0.08), (0.08, 0.04, 0.04), yaw=0.7, visibility=0.75)
    f = fuse_estimates(a, b)
    np.testing.assert_allclose(f.position, (0.3, 0.0, 0.06))
    np.testing.assert_allclose(f.size, (0.07, 0.04, 0.04))
    assert f.yaw == 0.7 and f.visibility == 0.75
    with pytest.raises(ValueError, match="different objects"):
        fuse_estimates(a, ObjectEstimate("p", (0, 0, 0), (1, 1, 1)))


def _gaussian(x: float, std: float, yaw: float = 0.3, size=(0.08, 0.04, 0.05)) -> ObjectEstimate:
    cov = np.diag([std**2, std**2, (std / 2) ** 2, (10 * std) ** 2])
    return ObjectEstimate("o", (x, 0.1, 0.03), size, yaw=yaw, visibility=0.5, covariance=cov)


def test_two_gaussians_fuse_by_precision_the_sharper_winning():
    """A wrist view from 20 cm (1 mm) and a scene view from 70 cm (7 mm): the fused mean
    lies between, near the sharp one, and is surer than either."""
    far, near = _gaussian(0.0, 0.007, yaw=0.35), _gaussian(0.02, 0.001, yaw=0.30)
    for f in (fuse_estimates(far, near), fuse_estimates(near, far)):
        w = (1 / 0.001**2) / (1 / 0.001**2 + 1 / 0.007**2)
        assert f.position[0] == pytest.approx(0.02 * w, abs=1e-6) and 0.0 < f.position[0] < 0.02
        assert f.position[0] > 0.019 and f.yaw == pytest.approx(0.30 * w + 0.35 * (1 - w), abs=1e-5)
        assert f.position_std[0] < 0.001 and f.position_std[0] == pytest.approx((1 / 0.001**2 + 1 / 0.007**2) ** -0.5, rel=1e-3)
        np.testing.assert_allclose(f.size, near.size)


@pytest.mark.parametrize("turn, swap", [(np.pi, False), (-np.pi, False), (np.pi / 2, True)])
def test_a_box_turned_by_half_a_turn_is_the_same_estimate(turn, swap):
    """Yaw is modulo the box symmetry: turned by pi (or by pi/2 with its sides named the
    other way round) the second look is the same box, and fusing it only sharpens."""
    a = _gaussian(0.0, 0.004, yaw=1.5)
    size = (a.size[1], a.size[0], a.size[2]) if swap else a.size
    b = ObjectEstimate("o", a.position, size, yaw=a.yaw + turn, visibility=0.5, covariance=a.covariance)
    f = fuse_estimates(a, b)
    np.testing.assert_allclose(f.position, a.position, atol=1e-9)
    np.testing.assert_allclose(f.size, a.size)
    assert abs(((f.yaw - a.yaw) + np.pi / 2) % np.pi - np.pi / 2) < 1e-9
    np.testing.assert_allclose(f.covariance_matrix, a.covariance_matrix / 2, atol=1e-10)


def test_an_exact_estimate_wins_and_unknown_uncertainty_falls_back_to_visibility():
    exact = ObjectEstimate("o", (0.1, 0.0, 0.0), (0.04,) * 3, covariance=np.zeros((4, 4)))
    assert fuse_estimates(_gaussian(0.0, 0.01), exact).position == pytest.approx(exact.position, abs=1e-6)
    unknown = ObjectEstimate("o", (0.4, 0.1, 0.03), (0.08, 0.04, 0.05), visibility=0.5)
    f = fuse_estimates(_gaussian(0.0, 0.001), unknown)
    assert f.covariance is None and f.position[0] == pytest.approx(0.2)


def test_the_distance_of_two_estimates_weighs_their_difference_by_both_covariances():
    """Two looks 1 cm apart in x, each 5 mm std: the difference's variance is their sum,
    so the squared distance is 0.01**2 / (2 * 0.005**2) = 2; a box turned by half a turn
    is no farther; without a covariance there is nothing to weigh."""
    a, b = _gaussian(0.0, 0.005), _gaussian(0.01, 0.005)
    assert estimate_distance2(a, b) == pytest.approx(2.0, rel=1e-6)
    turned = ObjectEstimate("o", b.position, b.size, yaw=b.yaw + np.pi, visibility=0.5, covariance=b.covariance)
    assert estimate_distance2(a, turned) == pytest.approx(2.0, rel=1e-6)
    assert estimate_distance2(a, ObjectEstimate("o", b.position, b.size)) is None
    with pytest.raises(ValueError, match="different objects"):
        estimate_distance2(a, ObjectEstimate("p", b.position, b.size, covariance=b.covariance))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"base_rate": 1.0}, "base_rate"),
        ({"eps": 0.0}, "eps"),
        ({"max_logit": float("inf")}, "max_logit"),
        ({"min_visibility": 1.0}, "min_visibility"),
    ],
)
def test_bad_config_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        FusionConfig(**kwargs)


def test_bad_looks_raise(make_belief):
    with pytest.raises(ValueError, match="not in the prior"):
        fuse(make_belief(("a", "b")), make_belief(("a", "z")))
    with pytest.raises(ValueError, match="at least one"):
        fuse_all([])


def test_discount_scales_log_odds_towards_the_base_rate(make_belief):
    from nesy_maniskill.symbolic.fusion import discount

    b = make_belief(OBJ, {On("a", "b"): 0.9, Clear("c"): 0.3}, default=0.2)
    half = discount(b, 0.5)
    for rel in (Relation.ON, Relation.CLEAR):
        p = atom_entries(np.asarray(b.probs[rel]))
        expected = 1.0 / (1.0 + np.exp(-0.5 * np.log(p / (1 - p))))
        assert np.allclose(atom_entries(np.asarray(half.probs[rel])), expected)
        assert np.allclose(atom_entries(np.asarray(discount(b, 1.0).probs[rel])), p)
        assert np.allclose(atom_entries(np.asarray(discount(b, 0.0).probs[rel])), 0.5)
    assert half.prob(On("a", "b")) == pytest.approx(0.75)  # odds 9 -> 3
    assert half.estimates == b.estimates
    with pytest.raises(ValueError, match=r"discount factor must lie in \[0, 1\]"):
        discount(b, 1.5)
