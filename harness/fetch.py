"""Downloading archives into the data cache: from ``http(s)://``, ``file://`` or a
directory, with checksums recorded, extraction that cannot escape the cache, and
installs that replace the previous data whole or not at all.
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import os
import secrets
import shutil
import stat
import tempfile
import time
import urllib.error
import urllib.parse
import urllib.request
import zipfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path, PurePosixPath

from .errors import HarnessError


def data_dir() -> Path:
    """``HARNESS_DATA_DIR``, or the per-user cache directory."""
    explicit = os.environ.get("HARNESS_DATA_DIR")
    if explicit:
        return Path(explicit).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "mapf-harness"


def normalise_source(source: str) -> str:
    """A base URL ending in ``/``; plain paths become ``file://`` URLs."""
    if "://" not in source:
        try:
            path = Path(source).expanduser().resolve()
            kind = "folder" if path.is_dir() else "file" if path.exists() else None
        except (OSError, RuntimeError) as error:  # a name too long, a symlink loop
            raise HarnessError(f"--from {source}: {getattr(error, 'strerror', None) or error}") from None
        if kind != "folder":
            raise HarnessError(f"--from {source}: {'is a file, not a' if kind else 'no such'} directory")
        return path.as_uri() + "/"
    try:
        scheme = urllib.parse.urlparse(source).scheme
    except ValueError as error:  # an unclosed IPv6 bracket, a bad port
        raise HarnessError(f"source {source}: not a valid URL ({error})") from None
    if scheme not in ("http", "https", "file"):
        raise HarnessError(f"source {source}: only http://, https:// and file:// URLs or a directory are supported")
    return source if source.endswith("/") else source + "/"


def sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


class Missing(Exception):
    """The source has no such file (404, or absent from a directory)."""


def download(url: str, target: Path, timeout: float = 60.0) -> None:
    """Fetch ``url`` to ``target`` through a temporary file, so a broken
    transfer never leaves a half-written archive behind."""
    target.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=target.parent, prefix=".part-")
    try:
        with os.fdopen(handle, "wb") as out:
            try:
                with urllib.request.urlopen(url, timeout=timeout) as response:
                    shutil.copyfileobj(response, out, 1 << 20)
            except urllib.error.HTTPError as error:
                if error.code == 404:
                    raise Missing(url) from None
                raise HarnessError(f"{url}: download failed: HTTP {error.code}") from None
            except urllib.error.URLError as error:
                reason = error.reason
                if isinstance(reason, FileNotFoundError) or "No such file" in str(reason):
                    raise Missing(url) from None
                raise HarnessError(f"{url}: download failed: {reason}") from None
            except OSError as error:
                raise HarnessError(f"{url}: download failed: {error}") from None
        os.replace(temporary, target)
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)


def fetch_checksums(base: str) -> dict[str, str]:
    """The source's ``SHA256SUMS`` if it publishes one, else an empty mapping."""
    with tempfile.TemporaryDirectory() as scratch:
        target = Path(scratch) / "SHA256SUMS"
        try:
            download(base + "SHA256SUMS", target)
        except (Missing, HarnessError):
            return {}
        sums: dict[str, str] = {}
        for line in target.read_text(errors="replace").splitlines():
            parts = line.split()
            if len(parts) == 2:
                sums[parts[1].lstrip("*")] = parts[0].lower()
        return sums


def safe_extract(archive: Path, destination: Path, label: str | None = None) -> list[str]:
    """Unpack a zip into ``destination``; refuse members that would land outside
    it (absolute paths, ``..``, symbolic links) and corrupted archives.
    Errors name the archive as ``label`` (its URL) when given."""
    shown = label or str(archive)
    try:
        with zipfile.ZipFile(archive) as bundle:
            members = bundle.infolist()
            root = destination.resolve()
            for member in members:
                _check_member(shown, root, member)
            bad = bundle.testzip()
            if bad is not None:
                raise HarnessError(f"{shown}: corrupted archive (bad CRC in {bad!r})")
            _unpack_in_place_of(bundle, destination)
            return [m.filename for m in members if not m.is_dir()]
    except zipfile.BadZipFile as error:
        raise HarnessError(f"{shown}: corrupted archive ({error})") from None
    except (zipfile.LargeZipFile, EOFError, ValueError) as error:
        raise HarnessError(f"{shown}: corrupted archive ({error})") from None


def _check_member(shown: str, root: Path, member: zipfile.ZipInfo) -> None:
    """Refuse a member that would land outside ``root``, or is a symbolic link."""
    name = member.filename
    pure = PurePosixPath(name.replace("\\", "/"))
    mode = member.external_attr >> 16
    if pure.is_absolute() or ".." in pure.parts or (len(name) > 1 and name[1] == ":"):
        raise HarnessError(f"{shown}: member {name!r} would escape the data directory; refusing")
    if stat.S_ISLNK(mode):
        raise HarnessError(f"{shown}: member {name!r} is a symbolic link; refusing")
    if not (root / pure).resolve().is_relative_to(root):
        raise HarnessError(f"{shown}: member {name!r} would escape the data directory; refusing")


def _unpack_in_place_of(bundle: zipfile.ZipFile, destination: Path) -> None:
    """Unpack beside ``destination``, then swap it in: a failed unpack leaves the old files."""
    staging = _fresh_dir(destination.parent, ".unpack-")
    try:
        bundle.extractall(staging)
        if destination.exists():
            shutil.rmtree(destination)
        os.replace(staging, destination)
    finally:
        if staging.exists():
            shutil.rmtree(staging)


def fetch_archives(
    base: str,
    archives: list[tuple[str, bool]],
    cache: Path,
    notify: Callable[[str], None] = lambda line: None,
    verify: Callable[[Path], None] = lambda staged: None,
) -> dict[str, object]:
    """Download and unpack ``archives`` (file name, required) from ``base`` as a
    new version of the dataset at ``cache``, and install it whole or not at all.

    The version is built in a folder ``.<name>-<id>`` beside ``cache``: each
    archive unpacked into ``<stem>/``, the archives kept in ``archives/``,
    checked against the source's ``SHA256SUMS``, then ``verify(folder)`` (which
    raises ``HarnessError`` to refuse it), then its record ``fetched.json`` (the
    source and every archive's SHA-256). ``cache`` is a symbolic link to the
    installed version, and one rename of a new link over it installs the next
    one, so a failure or a kill at any point leaves the previous version and
    its record as they were; what a killed fetch left behind is removed by the
    next. Fetches into one cache take turns (a lock file beside it).
    """
    base = normalise_source(base)
    _prepare(cache.parent)
    try:
        with _locked(cache, notify):
            _recover(cache)
            _remove_leftovers(cache)
            staging = _fresh_dir(cache.parent, f".{cache.name}-")
            try:
                record = _build(base, archives, staging, notify)
                verify(staging)
                (staging / "fetched.json").write_text(json.dumps(record, indent=2) + "\n")
                _swap_in(cache, staging)
            except BaseException:
                shutil.rmtree(staging, ignore_errors=True)
                raise
            _fsync_dir(cache.parent)
            _remove_leftovers(cache)
    except OSError as error:
        where = f" ({error.filename})" if error.filename else ""
        raise HarnessError(f"{cache}: cannot install the dataset: {error.strerror or error}{where}") from None
    return record


def recover(cache: Path) -> None:
    """Put back a dataset folder that a killed fetch had moved aside (see ``_swap_in``)."""
    if not os.path.lexists(cache) and _previous(cache).is_dir():
        try:
            with _locked(cache, lambda line: None):
                _recover(cache)
        except OSError as error:
            raise HarnessError(f"{cache}: cannot restore it from {_previous(cache)}: {error.strerror}") from None


def _build(
    base: str, archives: list[tuple[str, bool]], staging: Path, notify: Callable[[str], None]
) -> dict[str, object]:
    """Fetch every archive into ``staging``; the record of what was fetched."""
    published = fetch_checksums(base)
    record: dict[str, object] = {"source": base, "fetched_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    sums: dict[str, str] = {}
    for file_name, required in archives:
        digest = _fetch_archive(base, file_name, required, staging, published.get(file_name), notify)
        if digest is not None:
            sums[file_name] = digest
    record["sha256"] = sums
    return record


def _fetch_archive(
    base: str, file_name: str, required: bool, staging: Path, expected: str | None, notify: Callable[[str], None]
) -> str | None:
    """Download one archive into ``staging/archives``, check it against its
    published checksum and unpack it into ``staging/<stem>``; its SHA-256, or
    ``None`` for an optional archive the source lacks."""
    target = staging / "archives" / file_name
    notify(f"Fetching {base}{file_name}")
    try:
        download(base + file_name, target)
    except Missing:
        if required:
            raise HarnessError(f"{base}{file_name}: not found at the source") from None
        notify(f"Skipping {file_name}: the source does not have it")
        return None
    digest = sha256(target)
    if expected is not None and expected != digest:
        raise HarnessError(f"{base}{file_name}: checksum mismatch (expected {expected}, got {digest})")
    safe_extract(target, staging / Path(file_name).stem, base + file_name)
    return digest


def _prepare(folder: Path) -> None:
    """Create the data directory, or say in one line why it cannot be used."""
    shown = f"HARNESS_DATA_DIR {folder}" if folder == data_dir() and os.environ.get("HARNESS_DATA_DIR") else str(folder)
    if folder.exists() and not folder.is_dir():
        raise HarnessError(f"{shown}: is a file, not a directory")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        if not os.access(folder, os.W_OK | os.X_OK):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES))
    except OSError as error:
        raise HarnessError(f"{shown}: cannot write into it ({error.strerror or error})") from None


@contextmanager
def _locked(cache: Path, notify: Callable[[str], None]) -> Iterator[None]:
    """Hold the lock of ``cache`` (released by the kernel if the process dies)."""
    handle = os.open(cache.parent / f".{cache.name}.lock", os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            notify(f"Waiting for another fetch into {cache} to finish")
            fcntl.flock(handle, fcntl.LOCK_EX)
        yield
    finally:
        os.close(handle)


def _fresh_dir(parent: Path, prefix: str) -> Path:
    """A new empty folder ``prefix<random>`` in ``parent``, with the umask's
    permissions (unlike ``mkdtemp``'s owner-only ones: a shared cache stays readable)."""
    while True:
        folder = parent / f"{prefix}{secrets.token_hex(6)}"
        try:
            folder.mkdir()
            return folder
        except FileExistsError:
            continue


def _previous(cache: Path) -> Path:
    return cache.parent / f".{cache.name}.previous"


def _current(cache: Path) -> Path | None:
    """The version folder ``cache`` links to, when it is one of ours."""
    if not cache.is_symlink():
        return None
    target = Path(os.readlink(cache))
    return cache.parent / target if target.parent == Path(".") and target.name.startswith(f".{cache.name}-") else None


def _swap_in(cache: Path, staging: Path) -> None:
    """Make ``cache`` link to ``staging`` with one rename of a new link over it.

    A folder cannot be renamed over a folder, so a ``cache`` that is a folder
    itself (installed before versions existed) is first moved aside to
    ``.<name>.previous``; a kill between the two renames is undone by
    ``_recover`` on the next fetch or use.
    """
    link = cache.parent / f".{cache.name}.link"
    if os.path.lexists(link):
        link.unlink()
    os.symlink(staging.name, link)
    if cache.is_dir() and not cache.is_symlink():
        os.rename(cache, _previous(cache))
        try:
            os.replace(link, cache)
        except OSError:
            os.rename(_previous(cache), cache)
            raise
    else:
        os.replace(link, cache)


def _recover(cache: Path) -> None:
    if not os.path.lexists(cache) and _previous(cache).is_dir():
        os.rename(_previous(cache), cache)


def _remove_leftovers(cache: Path) -> None:
    """Remove versions other than the installed one, and what a killed fetch left."""
    current = _current(cache)
    leftovers = [p for p in cache.parent.glob(f".{cache.name}-*") if p != current]
    leftovers.append(cache.parent / f".{cache.name}.link")
    if os.path.lexists(cache):
        leftovers.append(_previous(cache))
    for path in leftovers:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        elif os.path.lexists(path):
            path.unlink()


def _fsync_dir(folder: Path) -> None:
    """Write ``folder``'s entries (the new link) to disk, where the system allows it."""
    with suppress(OSError):
        handle = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(handle)
        finally:
            os.close(handle)


def bundled_datasets() -> Path:
    """The project's ``datasets/`` folder: packed into wheels as ``harness/_datasets``."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "_datasets", here.parent / "datasets"):
        if candidate.is_dir():
            return candidate
    raise HarnessError("the bundled datasets folder is missing from this installation; reinstall mapf-harness")
