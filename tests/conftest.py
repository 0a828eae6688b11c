"""Test isolation: no external plugins, a private data cache, the shared mirror."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

# Before harness is imported anywhere: the suite never picks up what happens to be installed.
os.environ["HARNESS_LOAD_PLUGINS"] = ""
os.environ.pop("HARNESS_DEBUG", None)
_cache = tempfile.mkdtemp(prefix="harness-test-data-")
os.environ["HARNESS_DATA_DIR"] = _cache

ROOT = Path(__file__).resolve().parent.parent
MIRROR = Path(os.environ.get("HARNESS_TEST_MIRROR", ROOT.parent / "shared" / "datasets" / "movingai")).resolve()
os.environ["HARNESS_MOVINGAI_URL"] = MIRROR.as_uri()


@pytest.fixture(scope="session")
def mirror() -> Path:
    """The MovingAI mirror laid out like the benchmark's archives (CI points at it)."""
    if not (MIRROR / "mapf-map.zip").is_file():
        pytest.fail(f"MovingAI mirror not found at {MIRROR}; set HARNESS_TEST_MIRROR")
    return MIRROR


@pytest.fixture(scope="session")
def movingai(mirror: Path):  # type: ignore[no-untyped-def]
    """The movingai dataset, fetched once from the mirror through the normal code path."""
    from harness import plugins

    dataset = plugins.get_dataset("movingai")(notify=lambda line: None)
    if not dataset.fetched:
        dataset.fetch()
    return dataset


@pytest.fixture
def data_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A fresh, empty data cache for tests that fetch."""
    target = tmp_path / "data"
    monkeypatch.setenv("HARNESS_DATA_DIR", str(target))
    return target


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    import shutil

    shutil.rmtree(_cache, ignore_errors=True)
