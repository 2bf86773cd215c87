"""Shared fixtures: the built-in FMUs, built once per test session."""
from __future__ import annotations

import pytest

from fmus.build import BUILTIN_MODELS, build_fmu


@pytest.fixture(scope="session")
def builtin_fmus(tmp_path_factory) -> dict[tuple[str, int], object]:
    """``{(name, fmi_version): archive path}`` of every built-in model that has a model.c.

    Built into a session temp dir, so tests never depend on a stale cache.
    """
    out = tmp_path_factory.mktemp("fmus")
    return {(name, version): build_fmu(name, version, out)
            for name, model_dir in BUILTIN_MODELS.items() if (model_dir / "model.c").is_file()
            for version in (2, 3)}
