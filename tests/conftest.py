"""Shared fixtures: the repository root and a private compiled-code cache."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return ROOT


@pytest.fixture(autouse=True, scope="session")
def _private_cache(tmp_path_factory, request):
    """Keep compiled libraries of the test run in a temporary cache folder."""
    import os

    if "ARMSMC_CACHE" not in os.environ:
        os.environ["ARMSMC_CACHE"] = str(tmp_path_factory.mktemp("armsmc-cache"))
    yield
