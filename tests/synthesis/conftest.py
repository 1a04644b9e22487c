"""Shared fixtures: a small model (one switch sub-interval) keeps the synthesis tests fast."""

from __future__ import annotations

import pytest

from etcgen.config import load_params
from etcgen.synthesis.augmented import AugmentedSystem
from etcgen.synthesis.invariant import InvariantSet, invariant_set


@pytest.fixture(scope="session")
def aug() -> AugmentedSystem:
    return AugmentedSystem(load_params().replace("design", switch_subdivisions=1))


@pytest.fixture(scope="session")
def xi(aug: AugmentedSystem) -> InvariantSet:
    return invariant_set(aug, growth_steps=1)
