"""Every derived seed and random stream comes from here, built on numpy's ``SeedSequence``.

A *root* seed is what a user, a protocol or a config gives: any non-negative integer,
also 2**32 and beyond. Everything random that follows from it (the scenes of a
benchmark, a dataset's scene plans and split, noise generators) is derived from the root
and a tuple of *keys* naming what it is for (ints, or strings hashed stably). Arithmetic
such as ``1_000_000 * (seed + 1) + counter`` ran past ManiSkill's reset-seed limit
(``bench perception --seed 777000`` died) and let different purposes collide
(``seed + n`` gives the same stream for (0, 5) and (1, 4)); hashing through a seed
sequence does neither.

An evaluation's episode seeds are *not* derived: the protocol's seed is the env's reset
seed itself, so committed results stay comparable. This module imports nothing of ours,
so any part of the package may use it.
"""

from __future__ import annotations

import hashlib

import numpy as np

RESET_SEED_LIMIT = 2**31
"""Derived reset seeds lie in [0, 2**31): ManiSkill's ``reset(seed=s)`` seeds a
``RandomState``, which takes s < 2**32, and draws its own episode seeds below 2**31."""

Key = int | str


def check_seed(seed: object, what: str = "seed") -> int:
    """``seed`` as an int, or a one-line error: seeds are non-negative integers."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"{what} must be a non-negative integer, got {seed!r}")
    return int(seed)


def _word(key: Key) -> int:
    if isinstance(key, str):
        return int.from_bytes(hashlib.blake2b(key.encode(), digest_size=8).digest(), "little")
    return check_seed(key, "seed key")


def seed_sequence(seed: int, *keys: Key) -> np.random.SeedSequence:
    """The seed sequence of ``(seed, *keys)``; with int keys only it is numpy's own
    ``SeedSequence([seed, *keys])``, so ``np.random.default_rng([seed, k])`` streams
    made before this module existed are reproduced exactly. Like numpy's, it reads a
    trailing key 0 as absent, so each purpose should use keys of one fixed length."""
    return np.random.SeedSequence([check_seed(seed), *(_word(k) for k in keys)])


def derive_rng(seed: int, *keys: Key) -> np.random.Generator:
    """A generator for the stream ``(seed, *keys)``."""
    return np.random.default_rng(seed_sequence(seed, *keys))


def derive_seed(seed: int, *keys: Key) -> int:
    """A seed in [0, :data:`RESET_SEED_LIMIT`) for ``(seed, *keys)``, e.g. an env reset seed."""
    word = int(seed_sequence(seed, *keys).generate_state(1, np.uint32)[0])
    return word % RESET_SEED_LIMIT
