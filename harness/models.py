"""Published weights of learned methods: what each method declares, the data
cache they are fetched into, and loading them without unpickling code.

A learned policy declares its checkpoint as a ``Weights`` (class attribute
``weights``); ``harness models fetch NAME`` downloads it through
``harness.fetch.download`` into ``data_dir()/models/NAME/FILE``, checks the
declared SHA-256 and records what it fetched in ``fetched.json`` beside it. A
run uses ``--param weights=PATH`` when given, else the fetched copy
(``resolve_weights``), and stores the SHA-256 of the file it used.

torch is optional: it is imported only by ``load_state_dict`` and
``check_state_dict`` (and by a fetch, to check that what arrived loads, when
it is installed), so the core runs without it.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import secrets
import time
import urllib.parse
import urllib.request
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING, Any

from . import fetch
from .errors import HarnessError

if TYPE_CHECKING:
    import torch

_SHA256 = re.compile(r"[0-9a-f]{64}")
RECORD = "fetched.json"


@dataclass(frozen=True)
class Weights:
    """One method's published checkpoint.

    ``method`` is the name ``harness models fetch`` takes; ``file`` the file's
    name at ``source``, a base URL (``http(s)://`` or ``file://``, ending in
    ``/``), or ``None`` when the file cannot be downloaded by the harness
    (then ``manual`` tells the user where to get it). ``sha256`` and ``size``
    (bytes) are the published file's when known: a fetched file must match
    them. ``state_dict_key`` is where the state dict sits in the loaded file:
    ``None`` when the file is the state dict itself, else the key of the
    dictionary that holds it (``"model"``).
    """

    method: str
    file: str
    source: str | None
    sha256: str | None = None
    size: int | None = None
    licence: str = "unknown"
    state_dict_key: str | None = None
    manual: str = ""

    def __post_init__(self) -> None:
        if not self.method or "/" in self.method or self.method.startswith("."):
            raise ValueError(f"Weights.method must be a plain name, got {self.method!r}")
        if not self.file or PurePosixPath(self.file).name != self.file or self.file.startswith("."):
            raise ValueError(f"Weights.file must be a plain file name, got {self.file!r}")
        if self.sha256 is not None and not _SHA256.fullmatch(self.sha256):
            raise ValueError(f"Weights.sha256 must be 64 lowercase hex digits, got {self.sha256!r}")
        if self.source is not None and not self.source.endswith("/"):
            raise ValueError(f"Weights.source must be a base URL ending in '/', got {self.source!r}")
        if self.source is None and not self.manual:
            raise ValueError("Weights without a source must say where to get the file (manual)")

    @property
    def url(self) -> str | None:
        """Where ``harness models fetch`` downloads the file from by default."""
        return None if self.source is None else self.source + self.file

    def describe_layout(self) -> str:
        return "the file is the state dict" if self.state_dict_key is None else f"under key {self.state_dict_key!r}"


# The checkpoints of the methods the paper compares with, at the commits the
# reference read (``learned-baselines.md``). Sizes and checksums are given
# only where the file itself was measured.
DCC = Weights(
    "dcc",
    "128000.pth",
    "https://github.com/ZiyuanMa/DCC/raw/98516c9/saved_models/",
    licence="none stated (no licence file)",
)
DHC = Weights(
    "dhc",
    "337500.pth",
    "https://github.com/ZiyuanMa/DHC/raw/59286cb/models/",
    licence="none stated (no licence file)",
)
EPH = Weights("eph", "65000.pth", "https://github.com/ai4co/eph-mapf/raw/f6266aa/saved_models/eph_net/", licence="MIT")
SCRIMP = Weights(
    "scrimp",
    "net_checkpoint.pkl",
    None,
    licence="MIT",
    state_dict_key="model",
    manual=(
        "its weights are behind an external file-sharing link (see marmotlab/SCRIMP's README at df3e7d9); "
        "download net_checkpoint.pkl and run `harness models fetch scrimp --from PATH`"
    ),
)
FOLLOWER_LITE = Weights(
    "follower-lite",
    "checkpoint_000001248_20447232.pth",
    "https://github.com/AIRI-Institute/learn-to-follow/raw/7463ad2/model/follower-lite/checkpoint_p0/",
    sha256="57bc5acc8ea9fefe2bcab0ef572fe062195b3e0072e001c98201271cc6747fd0",
    size=54155,
    licence="MIT",
    state_dict_key="model",
)
PUBLISHED: dict[str, Weights] = {w.method: w for w in (DCC, DHC, EPH, SCRIMP, FOLLOWER_LITE)}


def declared() -> dict[str, Weights]:
    """Every registered policy's ``weights``, by method name (policies
    without torch installed included: fetching does not need it)."""
    from . import plugins

    kind = getattr(plugins, "POLICIES", None)
    found: dict[str, Weights] = {}
    if kind is None:
        return found
    for name, cls in sorted(kind.all().items()):
        weights = getattr(cls, "weights", None)
        if weights is None:
            continue
        if not isinstance(weights, Weights):
            raise HarnessError(f"policy {name}: weights must be a harness.models.Weights, got {weights!r}")
        other = found.setdefault(weights.method, weights)
        if other != weights:
            raise HarnessError(f"model {weights.method!r} is declared twice with different weights (policy {name})")
    return found


def get(name: str, known: Mapping[str, Weights] | None = None) -> Weights:
    """The declaration called ``name``; one line naming the known ones if none is."""
    table = declared() if known is None else known
    if name not in table:
        listed = ", ".join(sorted(table)) or "none (no learned policy is installed)"
        raise HarnessError(f"unknown model {name!r} (known: {listed})")
    return table[name]


def cache_folder(weights: Weights) -> Path:
    """Where ``weights`` is fetched to: ``data_dir()/models/<method>``."""
    return fetch.data_dir() / "models" / weights.method


def record(weights: Weights) -> dict[str, Any] | None:
    """What the last successful fetch recorded, or None when nothing usable was fetched."""
    where = cache_folder(weights)
    try:
        loaded = json.loads((where / RECORD).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(loaded, dict) or loaded.get("file") != weights.file or not (where / weights.file).is_file():
        return None
    return loaded


def fetch_weights(
    weights: Weights, source: str | None = None, notify: Callable[[str], None] = lambda line: None
) -> dict[str, Any]:
    """Download ``weights`` into the cache (``source``: a ``--from`` value) and
    record it; the record. The file is downloaded beside the installed copy,
    checked (SHA-256 and size when declared; that torch loads it when torch is
    installed) and only then renamed over it, so a failed fetch keeps the
    previous good copy."""
    url = _url(weights, source)
    where = cache_folder(weights)
    _writable(where)
    incoming = where / f".incoming-{secrets.token_hex(6)}-{weights.file}"
    try:
        notify(f"Fetching {url}")
        _download(weights, url, incoming, source)
        digest = _verified(weights, url, incoming)
        done: dict[str, Any] = {"method": weights.method, "file": weights.file, "source": url, "sha256": digest}
        done |= {"size": incoming.stat().st_size, "fetched_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        os.replace(incoming, where / weights.file)
        _write_record(where, done)
    except OSError as error:
        raise HarnessError(f"{where}: cannot install the weights: {error.strerror or error}") from None
    finally:
        if incoming.exists():
            incoming.unlink()
    return done


def _url(weights: Weights, source: str | None) -> str:
    """The file's URL: the declared one, or from ``--from`` (a directory, a
    base URL, a file path, or a URL ending in the file's name)."""
    if source is None:
        if weights.url is None:
            raise HarnessError(f"model {weights.method}: {weights.manual}")
        return weights.url
    if "://" in source:
        base = fetch.normalise_source(source)
        parsed = urllib.parse.urlparse(base)
        local = Path(urllib.request.url2pathname(parsed.path)) if parsed.scheme == "file" else None
        direct = local.is_file() if local else PurePosixPath(parsed.path).name == weights.file
        return base[:-1] if direct else base + weights.file
    path = Path(source).expanduser()
    if path.is_dir():
        return path.resolve().as_uri() + "/" + urllib.parse.quote(weights.file)
    if path.is_file():
        return path.resolve().as_uri()
    raise HarnessError(f"--from {source}: no such file or directory")


def _writable(where: Path) -> None:
    try:
        where.mkdir(parents=True, exist_ok=True)
        if not os.access(where, os.W_OK | os.X_OK):
            raise PermissionError(13, "Permission denied")
    except OSError as error:
        raise HarnessError(f"{where}: cannot write into it ({error.strerror or error})") from None


def _download(weights: Weights, url: str, target: Path, source: str | None) -> None:
    hint = (
        "check --from"
        if source
        else f"download it yourself and run `harness models fetch {weights.method} --from PATH`"
    )
    try:
        fetch.download(url, target)
    except fetch.Missing:
        raise HarnessError(f"{url}: not found at the source; {hint}") from None
    except HarnessError as error:
        raise HarnessError(f"{error}; {hint}") from None


def _verified(weights: Weights, url: str, staged: Path) -> str:
    """``staged``'s SHA-256, once it matches the declaration (and loads, when torch is installed)."""
    digest = fetch.sha256(staged)
    kept = "; the copy fetched before is kept" if record(weights) else ""
    if weights.sha256 is not None and digest != weights.sha256:
        raise HarnessError(f"{url}: checksum mismatch (expected {weights.sha256}, got {digest}){kept}")
    size = staged.stat().st_size
    if weights.size is not None and size != weights.size:
        raise HarnessError(f"{url}: size mismatch (expected {weights.size} bytes, got {size}){kept}")
    if importlib.util.find_spec("torch") is not None:
        try:
            load_state_dict(weights, staged, label=url)
        except HarnessError as error:
            raise HarnessError(f"{error}{kept}") from None
    return digest


def _write_record(where: Path, done: dict[str, Any]) -> None:
    temporary = where / f".{RECORD}.{secrets.token_hex(6)}"
    try:
        temporary.write_text(json.dumps(done, indent=2) + "\n")
        os.replace(temporary, where / RECORD)
    finally:
        if temporary.exists():
            temporary.unlink()


@dataclass(frozen=True)
class ResolvedWeights:
    """The checkpoint file a run uses, its SHA-256, and whether it came from
    ``--param weights=PATH`` (``"param"``) or the cache (``"fetched"``)."""

    path: Path
    sha256: str
    origin: str

    def stats(self) -> dict[str, str]:
        """What an adapter puts into ``context.stats``, stored with every result."""
        return {"weights_sha256": self.sha256, "weights_origin": self.origin}


def resolve_weights(weights: Weights, param: str | None) -> ResolvedWeights:
    """The file to load: ``param`` (``--param weights=PATH``; empty or None
    when not given), else the fetched copy, which must still be what was
    fetched and, when a checksum is declared, the published file."""
    if param:
        path = Path(param).expanduser()
        if not path.is_file():
            problem = "is a directory, not a file" if path.is_dir() else "no such file"
            raise HarnessError(f"--param weights={param}: {problem}")
        return ResolvedWeights(path, _digest_of(path), "param")
    done = record(weights)
    if done is None:
        how = (
            weights.manual
            if weights.url is None
            else f"run `harness models fetch {weights.method}` (or add --from PATH)"
        )
        raise HarnessError(f"model {weights.method}: weights not fetched; {how}, or pass --param weights=PATH")
    path = cache_folder(weights) / weights.file
    digest = _digest_of(path)
    expected = weights.sha256 or done.get("sha256")
    if digest != expected:
        raise HarnessError(
            f"{path}: SHA-256 {digest} is not the {'published' if weights.sha256 else 'fetched'} one ({expected}); "
            f"run `harness models fetch {weights.method}` again"
        )
    return ResolvedWeights(path, digest, "fetched")


def _digest_of(path: Path) -> str:
    stat = path.stat()
    return _cached_digest(str(path.resolve()), stat.st_size, stat.st_mtime_ns)


@lru_cache(maxsize=32)
def _cached_digest(path: str, size: int, mtime_ns: int) -> str:
    """A file's SHA-256, computed once per (path, size, modification time)."""
    return fetch.sha256(Path(path))


def _safe_globals() -> list[Any]:
    """The non-tensor types ``torch.load(weights_only=True)`` may rebuild
    besides its defaults: numpy scalars and dtypes (checkpoints written by
    training code keep numbers such as a best score as numpy scalars). They
    are plain data: allowing them runs no code from the file."""
    import numpy as np

    try:
        multiarray = importlib.import_module("numpy._core.multiarray")
    except ImportError:  # numpy 1
        multiarray = importlib.import_module("numpy.core.multiarray")
    scalar = multiarray.scalar
    dtypes = {type(np.dtype(code)) for code in "?bBhHiIlLqQefdgFDG"}
    return [scalar, (scalar, "numpy.core.multiarray.scalar"), np.dtype, *dtypes]


def load_state_dict(weights: Weights, path: Path, label: str | None = None) -> dict[str, torch.Tensor]:
    """The state dict in the checkpoint at ``path``, as ``weights`` says where
    it sits; never unpickles objects other than tensors, containers and
    numbers. A file that is missing, not a checkpoint, or holds no state dict
    there is one line naming it (``label``, its path by default)."""
    import torch

    shown = label or str(path)
    try:
        with torch.serialization.safe_globals(_safe_globals()):
            loaded = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise HarnessError(f"{shown}: no such file") from None
    except Exception as error:  # torch raises many types for a file it cannot read
        raise HarnessError(f"{shown}: not a checkpoint torch can load safely ({_reason(error)})") from None
    return _state_dict_in(weights, loaded, shown)


def _reason(error: BaseException) -> str:
    """A torch load error in a few words: the refused global, or its first line."""
    text = str(error)
    refused = re.search(r"Unsupported global: GLOBAL (\S+)", text)
    if refused:
        return f"it holds a {refused.group(1)} object, which weights_only loading refuses"
    lines = text.strip().splitlines()
    return lines[0] if lines else type(error).__name__


def _state_dict_in(weights: Weights, loaded: object, shown: str) -> dict[str, torch.Tensor]:
    import torch

    found = loaded
    if weights.state_dict_key is not None:
        if not isinstance(loaded, dict) or weights.state_dict_key not in loaded:
            keys = ", ".join(map(repr, list(loaded)[:8])) if isinstance(loaded, dict) else type(loaded).__name__
            raise HarnessError(f"{shown}: no state dict under key {weights.state_dict_key!r} (found: {keys})")
        found = loaded[weights.state_dict_key]
    if not isinstance(found, dict) or not found:
        raise HarnessError(f"{shown}: holds a {type(found).__name__}, not a state dict ({weights.describe_layout()})")
    for key, value in found.items():
        if not isinstance(key, str) or not isinstance(value, torch.Tensor):
            raise HarnessError(f"{shown}: entry {key!r} of the state dict is a {type(value).__name__}, not a tensor")
    return dict(found)


def check_state_dict(model: torch.nn.Module, state_dict: Mapping[str, torch.Tensor], label: str) -> None:
    """Load ``state_dict`` into ``model`` with ``strict=True``; a missing or
    unexpected key or a shape that differs is one line naming ``label`` (the
    file), the first such key and the shapes."""
    expected = model.state_dict()
    problem = _first_mismatch(expected, state_dict)
    if problem is None:
        try:
            model.load_state_dict(state_dict, strict=True)
            return
        except RuntimeError as error:
            problem = _reason(error)
    raise HarnessError(f"{label}: does not fit the {type(model).__name__} network: {problem}")


def load_weights(model: torch.nn.Module, weights: Weights, param: str | None) -> ResolvedWeights:
    """Resolve ``weights`` (``param``: ``--param weights=PATH``), load the
    state dict into ``model`` strictly; the file used, for ``context.stats``."""
    used = resolve_weights(weights, param)
    check_state_dict(model, load_state_dict(weights, used.path), str(used.path))
    return used


def _first_mismatch(expected: Mapping[str, torch.Tensor], given: Mapping[str, torch.Tensor]) -> str | None:
    missing = [key for key in expected if key not in given]
    unexpected = [key for key in given if key not in expected]
    shapes = [key for key in expected if key in given and tuple(given[key].shape) != tuple(expected[key].shape)]
    more = len(missing) + len(unexpected) + len(shapes) - 1
    tail = f" (and {more} more)" if more > 0 else ""
    if missing:
        key = missing[0]
        return f"missing key {key!r} (shape {_shape(expected[key])}){tail}"
    if unexpected:
        key = unexpected[0]
        return f"unexpected key {key!r} (shape {_shape(given[key])}){tail}"
    if shapes:
        key = shapes[0]
        return f"key {key!r} has shape {_shape(given[key])}, the network expects {_shape(expected[key])}{tail}"
    return None


def _shape(tensor: torch.Tensor) -> str:
    return str(tuple(int(n) for n in tensor.shape))
