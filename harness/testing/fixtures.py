"""Test isolation and fixtures for suites that drive the harness itself.

Import it from a ``conftest.py`` (``from harness.testing.fixtures import *``)
before anything else imports the harness: it turns external plugins off
(``HARNESS_LOAD_PLUGINS=""``), gives the session a private data cache, and
points the ``movingai`` dataset at a local mirror laid out like the
benchmark's archives (``HARNESS_TEST_MIRROR``, default
``../shared/datasets/movingai`` beside the checkout), so that tests fetch
through the same code path users do.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import pytest

os.environ["HARNESS_LOAD_PLUGINS"] = ""
os.environ.pop("HARNESS_DEBUG", None)
_CACHE = tempfile.mkdtemp(prefix="harness-test-data-")
os.environ["HARNESS_DATA_DIR"] = _CACHE

ROOT = Path(__file__).resolve().parents[2]
MIRROR = Path(os.environ.get("HARNESS_TEST_MIRROR", ROOT.parent / "shared" / "datasets" / "movingai")).resolve()
#: Published model weights laid out as their sources publish them (``HARNESS_TEST_MODELS``, default
#: ``../shared/models`` beside the checkout): tests fetch them through ``harness models fetch --from``.
MODELS = Path(os.environ.get("HARNESS_TEST_MODELS", ROOT.parent / "shared" / "models")).resolve()
os.environ["HARNESS_MOVINGAI_URL"] = MIRROR.as_uri()

__all__ = [
    "MODELS",
    "data_dir",
    "harness",
    "kill_after_finished",
    "mirror",
    "movingai",
    "pytest_sessionfinish",
    "run_into",
    "user_error",
]


@pytest.fixture(scope="session")
def mirror() -> Path:
    """The MovingAI mirror laid out like the benchmark's archives (CI points at it)."""
    if not (MIRROR / "mapf-map.zip").is_file():
        pytest.fail(f"MovingAI mirror not found at {MIRROR}; set HARNESS_TEST_MIRROR")
    return MIRROR


@pytest.fixture(scope="session")
def movingai(mirror: Path) -> Any:
    """The movingai dataset, fetched once from the mirror through the normal code path."""
    from harness import plugins

    dataset: Any = plugins.DATASETS.get("movingai")(notify=lambda line: None)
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
    shutil.rmtree(_CACHE, ignore_errors=True)


def kill_after_finished(command: list[str], count: int) -> None:
    """Start ``command``, SIGKILL it once it has printed ``count`` Finished lines."""
    process = subprocess.Popen(command, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    assert process.stderr is not None
    finished = 0
    for line in process.stderr:
        finished += line.startswith("Finished")
        if finished == count:
            os.kill(process.pid, signal.SIGKILL)
            break
    process.wait()
    assert process.returncode == -signal.SIGKILL


def run_into(out: object, solvers: tuple[str, ...], *args: str) -> None:
    """``harness run`` of each solver with ``args`` into the results file ``out``."""
    from click.testing import CliRunner

    from harness.cli import build

    for solver in solvers:
        command = ["run", "--solver", solver, *args, "--out", str(out)]
        done = CliRunner().invoke(build(), command, catch_exceptions=False)
        assert done.exit_code == 0, done.output


def harness(*args: str) -> Any:
    """``harness ARGS`` in this process (click's runner); the result has
    ``exit_code``, ``stdout`` and ``stderr``."""
    from click.testing import CliRunner

    from harness.cli import build

    return CliRunner().invoke(build(), list(args), catch_exceptions=False)


def user_error(result: Any, line: str, prefix: bool = False) -> None:
    """Check the harness's contract for a user's mistake: exit 2, nothing on
    stdout, no traceback, and ``Error: LINE`` as the last line of stderr
    (``prefix``: the line starts with ``LINE``)."""
    assert result.exit_code == 2, result.output
    last = result.stderr.splitlines()[-1]
    assert last.startswith(f"Error: {line}") if prefix else last == f"Error: {line}", last
    assert "Traceback" not in result.stderr and "Error" not in "".join(result.stderr.splitlines()[:-1])
    assert result.stdout == ""
