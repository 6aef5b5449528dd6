"""Fixtures of the evaluator's tests."""

from __future__ import annotations

import pytest
from episode_fns import make_protocol

from nesy_maniskill.eval.protocol import Protocol


@pytest.fixture
def protocol() -> Protocol:
    return make_protocol()
