"""Fixtures shared by the design tests."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def paper_feedback(model):
    """One H∞ solve (mixsyn) on the paper model, shared by the composite and tone tests."""
    from pms import synthesis

    return synthesis.design_feedback(model, method="mixsyn")
