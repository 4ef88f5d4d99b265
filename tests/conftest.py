"""Shared test fixtures.

The TGPO demo data is not part of the project (its licence is the authors'); it lives in
`../shared/fixtures/tgpo-demo/` next to the repository, and tests that need it skip when
it is absent. `TGPO_DEMO_DIR` in the environment points elsewhere if needed.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

# No test talks to the Hugging Face hub: models come from installed packages. Its telemetry thread (started by
# trainers) once crashed a CI run in getaddrinfo on a machine without network, so it is off, before anything
# imports huggingface_hub.
os.environ.setdefault("HF_HUB_DISABLE_TELEMETRY", "1")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_TGPO_DEMO = REPO_ROOT.parent / "shared" / "fixtures" / "tgpo-demo"


def tgpo_demo_path() -> Path:
    """Where the demo data should be (it may not exist)."""
    return Path(os.environ.get("TGPO_DEMO_DIR", DEFAULT_TGPO_DEMO))


@pytest.fixture(scope="session")
def tgpo_demo_dir() -> Path:
    """The TGPO demo data folder (with `scenes/` and `items.json`); skips the test when absent."""
    path = tgpo_demo_path()
    if not (path / "scenes").is_dir():
        pytest.skip(f"TGPO demo data not found at {path}")
    return path
