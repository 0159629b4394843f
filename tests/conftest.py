"""Shared fixtures: where the real demonstrations are, and their annotations.

The demonstrations live outside the repo (../shared/data/demos, or ITES_DEMOS_DIR); tests that
need them skip with a reason naming the folder when it is absent.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent


def demos_path() -> Path:
    """The folder of the real demonstrations (may not exist)."""
    env = os.environ.get("ITES_DEMOS_DIR")
    return Path(env) if env else REPO_ROOT.parent / "shared" / "data" / "demos"


@pytest.fixture(scope="session")
def demos_dir() -> Path:
    path = demos_path()
    if not (path / "ground_truth.json").is_file():
        pytest.skip(f"real demonstrations not found in {path} (set ITES_DEMOS_DIR)")
    return path


@pytest.fixture(scope="session")
def ground_truth(demos_dir: Path) -> dict:
    """ground_truth.json, with each video's entry reachable by name."""
    data = json.loads((demos_dir / "ground_truth.json").read_text())
    return {v["name"]: v for v in data["videos"]}
