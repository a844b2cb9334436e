"""Fixtures shared by the whole suite. tests/ mirrors python/pms: core/ holds the Rust bindings,
lti/, design/, synthesis/, identify/, io/, paper/ the packages, the top level the single modules.

``PMSModel`` is immutable (frozen, its Preisach never mutated: simulations run on reset copies),
so one instance per session is safe to share.
"""

from __future__ import annotations

import os

# One BLAS thread when pytest is run directly too (scripts/test.sh sets it as well): set before
# numpy is first imported, small matrices, a shared two-core machine.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import pms
import pytest


@pytest.fixture(scope="session")
def paper():
    """The paper's identified model (eqs. 23-24) with the documented default density."""
    return pms.PMSModel.paper()


@pytest.fixture(scope="session")
def model(paper):
    """The same model, under the name most design tests use."""
    return paper
