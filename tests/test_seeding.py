"""Derived seeds: any non-negative root works, purposes do not collide, old streams hold."""

import numpy as np
import pytest

from nesy_maniskill.seeding import RESET_SEED_LIMIT, check_seed, derive_rng, derive_seed


@pytest.mark.parametrize("root", [0, 1, 777000, 2**32 - 1, 2**32, 2**64 + 5])
def test_any_non_negative_root_gives_reset_seeds_in_range(root):
    seeds = [derive_seed(root, "scene", k) for k in range(50)]
    assert all(0 <= s < RESET_SEED_LIMIT for s in seeds)
    assert len(set(seeds)) == len(seeds)


def test_derivation_is_a_pure_function_of_root_and_keys():
    assert derive_seed(3, "scene", 7) == derive_seed(3, "scene", 7)
    np.testing.assert_array_equal(derive_rng(3, "noise").random(5), derive_rng(3, "noise").random(5))


def test_purposes_and_neighbouring_roots_do_not_collide():
    # seed + n arithmetic made (0, 5) and (1, 4) the same stream
    assert derive_seed(0, 5) != derive_seed(1, 4)
    assert derive_seed(4, "scene", 0) != derive_seed(4, "split", 0)


def test_int_keys_reproduce_numpys_own_seed_sequence_streams():
    """Streams that already went through SeedSequence (dataset plans and split, the
    oracle's flips, the wrapper's noise) are unchanged by routing them through here."""
    for parts in ([5], [5, 7], [0, 2**31], [123, 2**40]):
        np.testing.assert_array_equal(derive_rng(*parts).random(4), np.random.default_rng(parts).random(4))


@pytest.mark.parametrize("bad", [-1, 1.5, "3", None, True])
def test_bad_seeds_get_a_one_line_error(bad):
    with pytest.raises(ValueError, match="non-negative integer"):
        check_seed(bad)
    with pytest.raises(ValueError, match="non-negative integer"):
        derive_seed(0, "scene", bad) if isinstance(bad, int) else derive_rng(bad)
