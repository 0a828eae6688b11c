"""Every command's output and input paths at their edge cases: a file where a
folder should be, a folder that takes no new file, a name too long, a folder
where a file should be, a missing input, a data cache that is a file. Each ends
in one ``Error:`` line and exit 2, and nothing that existed is changed."""

from __future__ import annotations

import errno
import hashlib
import os
import shutil
import subprocess
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from harness.testing.fixtures import harness, run_into, user_error


@contextmanager
def locked(folder: Path) -> Iterator[Path]:
    """``folder`` taking no new file while inside: ``chattr +i`` for root (whom
    permissions do not stop), read-only permissions otherwise; the test is
    skipped where neither holds."""
    as_root = os.geteuid() == 0
    if as_root:
        if shutil.which("chattr") is None or subprocess.run(["chattr", "+i", str(folder)]).returncode:
            pytest.skip("no way to make a folder read-only for root here (chattr +i)")
    else:
        folder.chmod(0o555)
    try:
        try:
            (folder / ".probe").touch()
        except OSError:
            yield folder
        else:
            (folder / ".probe").unlink()
            pytest.skip(f"{folder} still takes new files")
    finally:
        if as_root:
            subprocess.run(["chattr", "-i", str(folder)], check=True)
        else:
            folder.chmod(0o755)


def snapshot(root: Path) -> dict[str, tuple[str, int]]:
    """Every file under ``root``: its bytes' digest and modification time."""
    return {
        str(path.relative_to(root)): (hashlib.sha256(path.read_bytes()).hexdigest(), path.stat().st_mtime_ns)
        for path in sorted(root.rglob("*"))
        if path.is_file()
    }


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A results file with one solved run (builtin data: no download)."""
    out = tmp_path_factory.mktemp("paths") / "r.db"
    run_into(out, ("pp",), "--dataset", "builtin", "--agents", "2")
    return out


def experiment(folder: Path) -> Path:
    spec = folder / "lab.toml"
    spec.write_text(
        'name = "lab"\ndataset = "builtin"\n[[instances]]\nmap = "lab-6x6"\nagents = [2]\ngenerate = 1\nseed = 0\n'
        '[[solvers]]\nsolver = "pp"\ntime_limit = 5\n'
    )
    return spec


#: Each command with its path to vary (``{}``) and the suffix that path takes.
WRITERS: dict[str, tuple[Callable[[Path, str], list[str]], str]] = {
    "run --out": (lambda r, p: ["run", "--solver", "pp", "--dataset", "builtin", "--agents", "2", "--out", p], ".db"),
    "sweep --out": (lambda r, p: ["sweep", str(experiment(r.parent)), "--workers", "1", "--out", p], ".db"),
    "export --out": (lambda r, p: ["export", str(r), "--run", "1", "--format", "json", "--out", p], ".json"),
    "export --all --out": (lambda r, p: ["export", str(r), "--all", "--format", "visualizer", "--out", p], ""),
    "show --out": (lambda r, p: ["show", str(r), "--run", "1", "--out", p], ".svg"),
    "plot --out": (lambda r, p: ["plot", str(r), "--out", p], ""),
}


@pytest.fixture
def work(results: Path, tmp_path: Path) -> Path:
    """A folder holding a copy of the results and a regular file."""
    shutil.copy(results, tmp_path / "r.db")
    (tmp_path / "notes.txt").write_text("keep me\n")
    return tmp_path


def refused(work: Path, args: list[str], line: str = "") -> str:
    """Run ``args``: the user-error contract (the last line starting with
    ``Error: LINE``), nothing under ``work`` changed; the line it printed."""
    before = snapshot(work)
    done = harness(*args)
    user_error(done, line, prefix=True)
    assert snapshot(work) == before
    return str(done.stderr.splitlines()[-1])


@pytest.mark.parametrize("command", WRITERS)
def test_a_path_under_a_regular_file(work: Path, command: str) -> None:
    make, suffix = WRITERS[command]
    target = work / "notes.txt" / f"out{suffix}"
    assert f"{work / 'notes.txt'} is a file, not a folder" in refused(work, make(work / "r.db", str(target)))


@pytest.mark.parametrize("command", WRITERS)
def test_a_folder_that_takes_no_new_file(work: Path, command: str) -> None:
    make, suffix = WRITERS[command]
    shut = work / "shut"
    shut.mkdir()
    args = make(work / "r.db", str(shut / f"out{suffix}"))
    with locked(shut):
        line = refused(work, args)
        assert sorted(shut.iterdir()) == []
    assert str(shut) in line and line.endswith(("Permission denied", "Operation not permitted")), line


@pytest.mark.parametrize("command", [c for c, (_, suffix) in WRITERS.items() if not suffix])
def test_an_output_folder_that_takes_no_new_file(work: Path, command: str) -> None:
    make, _ = WRITERS[command]
    shut = work / "shut"
    shut.mkdir()
    with locked(shut):
        line = refused(work, make(work / "r.db", str(shut)))
        assert sorted(shut.iterdir()) == []
    assert line.startswith(f"Error: --out {shut}") and ": cannot write" in line, line


@pytest.mark.parametrize("command", WRITERS)
def test_a_name_too_long(work: Path, command: str) -> None:
    make, suffix = WRITERS[command]
    line = refused(work, make(work / "r.db", str(work / ("n" * 300 + suffix))))
    assert line.endswith(os.strerror(errno.ENAMETOOLONG)), line


@pytest.mark.parametrize("command", [c for c, (_, suffix) in WRITERS.items() if suffix])
def test_a_folder_where_a_file_is_expected(work: Path, command: str) -> None:
    make, suffix = WRITERS[command]
    folder = work / f"folder{suffix}"
    folder.mkdir()
    (folder / "inside.txt").write_text("kept\n")
    assert f"--out {folder}: is a directory" in refused(work, make(work / "r.db", str(folder)))


@pytest.mark.parametrize("command", [c for c, (_, suffix) in WRITERS.items() if not suffix])
def test_a_file_where_a_folder_is_expected(work: Path, command: str) -> None:
    make, _ = WRITERS[command]
    refused(work, make(work / "r.db", str(work / "notes.txt")), f"--out {work / 'notes.txt'}: is a file, not a folder")


@pytest.mark.parametrize(
    "args",
    [
        ["table", "{}"],
        ["export", "{}", "--all", "--format", "json"],
        ["show", "{}", "--run", "1", "--out", "a.svg"],
        ["plot", "{}", "--out", "figures"],
    ],
    ids=lambda args: args[0],
)
@pytest.mark.parametrize("case", ["missing", "folder", "not a store"])
def test_a_results_input_that_is_not_a_results_file(
    work: Path, monkeypatch: pytest.MonkeyPatch, args: list[str], case: str
) -> None:
    given = {"missing": work / "none.db", "folder": work, "not a store": work / "notes.txt"}[case]
    expected = {
        "missing": f"{given}: no such results file",
        "folder": f"Invalid value for 'RESULTS': File '{given}' is a directory.",  # click's own check
        "not a store": f"{given}: not a harness results database (file is not a database)",
    }[case]
    monkeypatch.chdir(work)
    refused(work, [part.replace("{}", str(given)) for part in args], expected)
    assert not (work / "figures").exists() and not (work / "a.svg").exists()


@pytest.mark.parametrize(
    "args", [["--run", "1", "--format", "json"], ["--run", "1", "--format", "visualizer"]], ids=["json", "visualizer"]
)
def test_an_output_that_is_the_results_file_itself(work: Path, args: list[str]) -> None:
    results = work / "r.db"
    refused(work, ["export", str(results), *args, "--out", str(results)], f"--out {results}: is the input {results}")


def test_a_data_cache_that_is_a_file(movingai, work: Path, monkeypatch: pytest.MonkeyPatch) -> None:  # type: ignore[no-untyped-def]
    run_into(work / "m.db", ("pp",), "--map", "random-32-32-20", "--scen", "1", "--agents", "2")
    monkeypatch.setenv("HARNESS_DATA_DIR", str(work / "notes.txt"))
    run = ["run", "--solver", "pp", "--map", "random-32-32-20", "--agents", "2", "--out", str(work / "n.db")]
    assert "notes.txt" in refused(work, run)
    show = ["show", str(work / "m.db"), "--run", "1", "--out", str(work / "a.svg")]
    assert "notes.txt" in refused(work, show)


@pytest.mark.parametrize("command", ["run", "sweep"])
def test_a_bad_results_file_fails_before_any_download(data_dir: Path, tmp_path: Path, command: str) -> None:
    (tmp_path / "notes.txt").write_text("not a folder")
    out = str(tmp_path / "notes.txt" / "r.db")
    experiment = tmp_path / "e.toml"
    experiment.write_text('[[instances]]\nmap = "empty-16-16"\nagents = [2]\n[[solvers]]\nsolver = "pp"\ntime_limit = 5\n')
    args = ["run", "--solver", "pp", "--agents", "2", "--out", out] if command == "run" else ["sweep", str(experiment), "--out", out]
    user_error(harness(*args), f"{out}: {tmp_path / 'notes.txt'} is a file, not a folder")
    assert not data_dir.exists()  # the movingai dataset was not fetched for a run that could not be stored


@pytest.mark.parametrize(
    ("source", "line"),
    [
        ("missing", "--from {w}/missing: no such directory"),
        ("notes.txt", "--from {w}/notes.txt: is a file, not a directory"),
        ("notes.txt/below", "--from {w}/notes.txt/below: no such directory"),
        ("y" * 300, "--from {w}/" + "y" * 300 + ": File name too long"),
        ("http://[unclosed", "source http://[unclosed: not a valid URL (Invalid IPv6 URL)"),
        ("ftp://host/", "source ftp://host/: only http://, https:// and file:// URLs or a directory are supported"),
    ],
)
def test_a_fetch_source_at_the_path_cases(data_dir: Path, tmp_path: Path, source: str, line: str) -> None:
    (tmp_path / "notes.txt").write_text("not a folder")
    given = source if "://" in source else str(tmp_path / source)
    user_error(harness("datasets", "fetch", "movingai", "--from", given), line.format(w=tmp_path))
    assert not (data_dir / "movingai").exists()


@pytest.mark.parametrize("run", ["0", "-1", str(2**64)])
def test_a_run_id_that_no_run_has(results: Path, tmp_path: Path, run: str) -> None:
    line = f"--run {run}: no run with this id in {results}"
    user_error(harness("export", str(results), "--run", run, "--format", "json"), line)
    user_error(harness("show", str(results), "--run", run, "--out", str(tmp_path / "a.svg")), line)
