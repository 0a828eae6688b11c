"""Downloading archives into the data cache: from ``http(s)://``, ``file://`` or a
directory, with checksums recorded and extraction that cannot escape the cache.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import stat
import tempfile
import time
import urllib.error
import urllib.parse
import urllib.request
import zipfile
from collections.abc import Callable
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
        path = Path(source).expanduser().resolve()
        if not path.is_dir():
            raise HarnessError(f"--from {source}: no such directory")
        return path.as_uri() + "/"
    scheme = urllib.parse.urlparse(source).scheme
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
    staging = Path(tempfile.mkdtemp(dir=destination.parent, prefix=".unpack-"))
    try:
        bundle.extractall(staging)
        if destination.exists():
            shutil.rmtree(destination)
        os.replace(staging, destination)
    finally:
        if staging.exists():
            shutil.rmtree(staging)


def fetch_archives(
    base: str, archives: list[tuple[str, bool]], cache: Path, notify: Callable[[str], None] = lambda line: None
) -> dict[str, object]:
    """Download and unpack ``archives`` (file name, required) from ``base`` into ``cache``.

    Each archive lands in ``cache/<stem>/``; the manifest ``cache/fetched.json``
    records the source and every archive's SHA-256.
    """
    base = normalise_source(base)
    cache.mkdir(parents=True, exist_ok=True)
    published = fetch_checksums(base)
    record: dict[str, object] = {"source": base, "fetched_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    sums: dict[str, str] = {}
    for file_name, required in archives:
        digest = _fetch_archive(base, file_name, required, cache, published.get(file_name), notify)
        if digest is not None:
            sums[file_name] = digest
    record["sha256"] = sums
    (cache / "fetched.json").write_text(json.dumps(record, indent=2) + "\n")
    return record


def _fetch_archive(
    base: str, file_name: str, required: bool, cache: Path, expected: str | None, notify: Callable[[str], None]
) -> str | None:
    """Download one archive, check it against its published checksum and unpack
    it; its SHA-256, or ``None`` for an optional archive the source lacks."""
    target = cache / "archives" / file_name
    incoming = target.with_name(file_name + ".new")
    notify(f"Fetching {base}{file_name}")
    try:
        download(base + file_name, incoming)
    except Missing:
        if required:
            raise HarnessError(f"{base}{file_name}: not found at the source") from None
        notify(f"Skipping {file_name}: the source does not have it")
        return None
    try:
        digest = sha256(incoming)
        if expected is not None and expected != digest:
            raise HarnessError(f"{base}{file_name}: checksum mismatch (expected {expected}, got {digest})")
        # What was unpacked before stays until the new archive unpacked cleanly.
        safe_extract(incoming, cache / Path(file_name).stem, base + file_name)
        os.replace(incoming, target)
    finally:
        if incoming.exists():
            incoming.unlink()
    return digest


def bundled_datasets() -> Path:
    """The project's ``datasets/`` folder: packed into wheels as ``harness/_datasets``."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "_datasets", here.parent / "datasets"):
        if candidate.is_dir():
            return candidate
    raise HarnessError("the bundled datasets folder is missing from this installation; reinstall mapf-harness")
