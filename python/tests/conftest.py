"""Shared set-up: the repository (for the golden files and scenarios) and the ctwin binary."""

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
CUBE = REPO / "scenarios" / "scenarios" / "cube-120g-closed.toml"


@pytest.fixture(scope="session")
def ctwin_binary():
    import ctwin

    binary = ctwin.find_ctwin()  # CTWIN or PATH; scripts/test sets CTWIN
    os.environ["CTWIN"] = binary
    return binary


@pytest.fixture(scope="module")
def twin(ctwin_binary):
    import ctwin

    with ctwin.Twin(CUBE, seed=1, fast=True) as t:
        yield t
