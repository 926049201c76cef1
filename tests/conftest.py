"""Shared fixtures: the real TriFingerPro model and a MuJoCo simulator of it."""

from __future__ import annotations

import pytest

import handqp


@pytest.fixture(scope="session")
def pro() -> handqp.HandModel:
    return handqp.trifingerpro()


@pytest.fixture(scope="session")
def edu() -> handqp.HandModel:
    return handqp.trifingeredu()
