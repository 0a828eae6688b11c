"""Published weights: ``harness models list|fetch``, ``resolve_weights`` and
safe checkpoint loading, against the mirrored Follower-lite checkpoint (reached
through a ``file://`` source, as users reach a published one)."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from harness import models, plugins
from harness.errors import HarnessError
from harness.hookspecs import hookimpl
from harness.interfaces import Policy
from harness.models import Weights
from harness.testing.fixtures import MODELS, harness, user_error

torch = pytest.importorskip("torch")

MIRROR = MODELS / "follower-lite"
CHECKPOINT = MIRROR / "checkpoint_000001248_20447232.pth"
FOLLOWER = models.FOLLOWER_LITE

# The Follower-lite network's keys and shapes as learned-baselines.md lists them; the reference
# writes them under the checkpoint's "model" entry (``model.encoder...``), the state dict's own keys
# have no prefix.
FOLLOWER_KEYS = {
    "encoder.conv_head.0.weight": (8, 2, 3, 3),
    "encoder.conv_head.0.bias": (8,),
    "encoder.conv_head.1.res_block_core.1.weight": (8, 8, 3, 3),
    "encoder.conv_head.1.res_block_core.1.bias": (8,),
    "encoder.conv_head.1.res_block_core.3.weight": (8, 8, 3, 3),
    "encoder.conv_head.1.res_block_core.3.bias": (8,),
    "critic_linear.weight": (1, 392),
    "critic_linear.bias": (1,),
    "action_parameterization.distribution_linear.weight": (5, 392),
    "action_parameterization.distribution_linear.bias": (5,),
}


class _Kind:
    """Stands in for ``plugins.POLICIES``: ``all()`` is every policy class by name."""

    def __init__(self, *classes: Any) -> None:
        self.classes = {cls.name: cls for cls in classes}

    def all(self) -> dict[str, type]:
        return dict(self.classes)


def _policy(name: str, weights: object) -> type:
    class MadeUp:
        pass

    MadeUp.name = name  # type: ignore[attr-defined]
    MadeUp.weights = weights  # type: ignore[attr-defined]
    return MadeUp


@pytest.fixture
def declared(monkeypatch: pytest.MonkeyPatch) -> Any:
    """Declare policies' weights (``declared(("policy", weights), ...)``); Follower-lite and SCRIMP by default."""

    def declare(*pairs: tuple[str, object]) -> None:
        monkeypatch.setattr(plugins, "POLICIES", _Kind(*(_policy(n, w) for n, w in pairs)), raising=False)

    declare(("follower-lite", FOLLOWER), ("scrimp", models.SCRIMP))
    return declare


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _installed(data_dir: Path) -> Path:
    return data_dir / "models" / "follower-lite" / CHECKPOINT.name


def _fetch_from_mirror() -> None:
    done = harness("models", "fetch", "follower-lite", "--from", MIRROR.as_uri() + "/")
    assert done.exit_code == 0, done.output


def test_follower_lite_declaration_matches_the_mirrored_file() -> None:
    assert FOLLOWER.sha256 == _digest(CHECKPOINT)
    assert FOLLOWER.size == CHECKPOINT.stat().st_size == 54155


def test_fetch_from_a_file_url_installs_and_records_the_checkpoint(data_dir: Path, declared: Any) -> None:
    _fetch_from_mirror()
    installed = _installed(data_dir)
    assert installed.read_bytes() == CHECKPOINT.read_bytes()
    done = json.loads((installed.parent / "fetched.json").read_text())
    assert done["sha256"] == _digest(CHECKPOINT)
    assert done["source"] == MIRROR.as_uri() + "/" + CHECKPOINT.name
    assert done["size"] == 54155 and done["fetched_at"].endswith("Z")
    assert sorted(p.name for p in installed.parent.iterdir()) == [CHECKPOINT.name, "fetched.json"]


def test_list_shows_what_is_fetched_with_its_sha256(data_dir: Path, declared: Any) -> None:
    before = {row["name"]: row for row in json.loads(harness("models", "list", "--json").stdout)}
    assert not before["follower-lite"]["fetched"] and not before["scrimp"]["fetched"]
    assert before["scrimp"]["source"].startswith("none: ") and before["scrimp"]["sha256"] is None
    _fetch_from_mirror()
    after = {row["name"]: row for row in json.loads(harness("models", "list", "--json").stdout)}
    row = after["follower-lite"]
    assert row["fetched"] and row["sha256"] == _digest(CHECKPOINT) and row["size"] == 54155
    assert row["file"] == CHECKPOINT.name and row["licence"] == "MIT"
    assert row["path"] == str(_installed(data_dir))
    text = harness("models", "list").stdout.splitlines()
    assert "follower-lite  fetched" in text and "scrimp  not fetched" in text
    assert f"  sha256   {_digest(CHECKPOINT)}" in text


def test_a_corrupted_source_fails_the_checksum_and_keeps_the_good_copy(
    data_dir: Path, declared: Any, tmp_path: Path
) -> None:
    _fetch_from_mirror()
    record = (_installed(data_dir).parent / "fetched.json").read_bytes()
    bad = tmp_path / "bad"
    bad.mkdir()
    data = bytearray(CHECKPOINT.read_bytes())
    data[1000] ^= 0xFF
    (bad / CHECKPOINT.name).write_bytes(bytes(data))
    result = harness("models", "fetch", "follower-lite", "--from", str(bad))
    user_error(
        result,
        f"{(bad / CHECKPOINT.name).as_uri()}: checksum mismatch (expected {FOLLOWER.sha256}, "
        f"got {hashlib.sha256(data).hexdigest()}); the copy fetched before is kept",
    )
    assert _installed(data_dir).read_bytes() == CHECKPOINT.read_bytes()
    assert (_installed(data_dir).parent / "fetched.json").read_bytes() == record
    assert sorted(p.name for p in _installed(data_dir).parent.iterdir()) == [CHECKPOINT.name, "fetched.json"]


def test_from_a_directory_and_from_a_file_of_another_name(data_dir: Path, declared: Any, tmp_path: Path) -> None:
    assert harness("models", "fetch", "follower-lite", "--from", str(MIRROR)).exit_code == 0
    assert _installed(data_dir).read_bytes() == CHECKPOINT.read_bytes()
    renamed = tmp_path / "downloaded.pth"
    shutil.copyfile(CHECKPOINT, renamed)
    done = harness("models", "fetch", "follower-lite", "--from", str(renamed))
    assert done.exit_code == 0, done.output
    assert json.loads((_installed(data_dir).parent / "fetched.json").read_text())["source"] == renamed.as_uri()
    assert _installed(data_dir).read_bytes() == CHECKPOINT.read_bytes()


def test_unknown_model_names_the_known_ones(data_dir: Path, declared: Any) -> None:
    user_error(harness("models", "fetch", "folower"), "unknown model 'folower' (known: follower-lite, scrimp)")


def test_a_source_without_the_file(data_dir: Path, declared: Any, tmp_path: Path) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    user_error(
        harness("models", "fetch", "follower-lite", "--from", empty.as_uri()),
        f"{empty.as_uri()}/{CHECKPOINT.name}: not found at the source; check --from",
    )
    user_error(
        harness("models", "fetch", "follower-lite", "--from", str(empty / "nope")),
        f"--from {empty}/nope: no such file or directory",
    )
    assert not _installed(data_dir).exists()


def test_an_unreachable_source_says_to_use_from(data_dir: Path, declared: Any) -> None:
    offline = Weights("offline", "w.pth", "http://127.0.0.1:9/", licence="MIT")
    declared(("offline", offline))
    result = harness("models", "fetch", "offline")
    user_error(result, "http://127.0.0.1:9/w.pth: download failed: ", prefix=True)
    assert result.stderr.rstrip().endswith("; download it yourself and run `harness models fetch offline --from PATH`")


def test_weights_without_a_source_say_where_to_get_them(data_dir: Path, declared: Any) -> None:
    user_error(harness("models", "fetch", "scrimp"), f"model scrimp: {models.SCRIMP.manual}")
    assert "download net_checkpoint.pkl" in models.SCRIMP.manual and "--from PATH" in models.SCRIMP.manual


def test_an_unwritable_cache_is_one_line(data_dir: Path, declared: Any) -> None:
    data_dir.write_text("not a folder")
    result = harness("models", "fetch", "follower-lite", "--from", str(MIRROR))
    user_error(result, f"{data_dir}/models/follower-lite: cannot write into it (", prefix=True)


def test_a_file_that_is_not_a_checkpoint_is_refused(data_dir: Path, declared: Any, tmp_path: Path) -> None:
    unchecked = Weights("unchecked", "w.pth", None, manual="use --from")
    declared(("unchecked", unchecked))
    (tmp_path / "w.pth").write_text("<html>not found</html>")
    result = harness("models", "fetch", "unchecked", "--from", str(tmp_path))
    user_error(result, f"{(tmp_path / 'w.pth').as_uri()}: not a checkpoint torch can load safely (", prefix=True)
    assert not (data_dir / "models" / "unchecked" / "w.pth").exists()


def test_resolve_prefers_the_param_then_the_fetched_copy(data_dir: Path, declared: Any, tmp_path: Path) -> None:
    with pytest.raises(HarnessError, match=r"^model follower-lite: weights not fetched; run `harness models fetch"):
        models.resolve_weights(FOLLOWER, None)
    missing = tmp_path / "missing.pth"
    with pytest.raises(HarnessError) as error:
        models.resolve_weights(FOLLOWER, str(missing))
    assert str(error.value) == f"--param weights={missing}: no such file"
    _fetch_from_mirror()
    fetched = models.resolve_weights(FOLLOWER, "")
    assert (fetched.path, fetched.sha256, fetched.origin) == (_installed(data_dir), _digest(CHECKPOINT), "fetched")
    assert fetched.stats() == {"weights_sha256": _digest(CHECKPOINT), "weights_origin": "fetched"}
    own = tmp_path / "own.pth"
    torch.save({"model": {"w": torch.zeros(2)}}, own)
    given = models.resolve_weights(FOLLOWER, str(own))
    assert (given.path, given.sha256, given.origin) == (own, _digest(own), "param")


def test_resolve_refuses_a_fetched_copy_changed_since(data_dir: Path, declared: Any) -> None:
    _fetch_from_mirror()
    installed = _installed(data_dir)
    installed.write_bytes(installed.read_bytes()[:-1])
    with pytest.raises(HarnessError) as error:
        models.resolve_weights(FOLLOWER, None)
    assert str(error.value) == (
        f"{installed}: SHA-256 {_digest(installed)} is not the published one ({FOLLOWER.sha256}); "
        "run `harness models fetch follower-lite` again"
    )


def test_scrimp_not_fetched_says_where_to_get_it(data_dir: Path) -> None:
    with pytest.raises(HarnessError) as error:
        models.resolve_weights(models.SCRIMP, None)
    assert (
        str(error.value) == f"model scrimp: weights not fetched; {models.SCRIMP.manual}, or pass --param weights=PATH"
    )


def test_the_follower_lite_state_dict_has_the_published_keys_and_shapes() -> None:
    state = models.load_state_dict(FOLLOWER, CHECKPOINT)
    assert {key: tuple(value.shape) for key, value in state.items()} == FOLLOWER_KEYS
    assert all(value.dtype == torch.float32 for value in state.values())


class _FollowerLite(torch.nn.Module):
    """A module with the Follower-lite keys and shapes the reference lists (its forward pass is not needed here)."""

    def __init__(self) -> None:
        super().__init__()
        core = torch.nn.Sequential(torch.nn.ReLU(), torch.nn.Conv2d(8, 8, 3), torch.nn.ReLU(), torch.nn.Conv2d(8, 8, 3))
        block = torch.nn.Module()
        block.res_block_core = core
        self.encoder = torch.nn.Module()
        self.encoder.conv_head = torch.nn.Sequential(torch.nn.Conv2d(2, 8, 3), block)
        self.critic_linear = torch.nn.Linear(392, 1)
        self.action_parameterization = torch.nn.Module()
        self.action_parameterization.distribution_linear = torch.nn.Linear(392, 5)


def test_load_weights_fills_a_network_from_the_fetched_copy(data_dir: Path, declared: Any) -> None:
    _fetch_from_mirror()
    network = _FollowerLite()
    used = models.load_weights(network, FOLLOWER, "")
    assert used.sha256 == _digest(CHECKPOINT) and used.origin == "fetched"
    scalar = np._core.multiarray.scalar
    allowed = [(scalar, "numpy.core.multiarray.scalar"), np.dtype, type(np.dtype("float64"))]
    with torch.serialization.safe_globals(allowed):
        raw = torch.load(CHECKPOINT, map_location="cpu", weights_only=True)["model"]
    assert all(torch.equal(network.state_dict()[key], raw[key]) for key in FOLLOWER_KEYS)


def test_loading_never_unpickles_objects(tmp_path: Path) -> None:
    path = tmp_path / "evil.pth"
    torch.save({"model": {"w": torch.zeros(1)}, "extra": Path("/")}, path)
    with pytest.raises(HarnessError) as error:
        models.load_state_dict(FOLLOWER, path)
    assert str(error.value).startswith(f"{path}: not a checkpoint torch can load safely (it holds a pathlib.")
    assert str(error.value).endswith("object, which weights_only loading refuses)")


def test_the_state_dict_must_be_where_the_declaration_says(tmp_path: Path) -> None:
    plain = tmp_path / "plain.pth"
    torch.save({"w": torch.zeros(1)}, plain)
    with pytest.raises(HarnessError) as error:
        models.load_state_dict(FOLLOWER, plain)
    assert str(error.value) == f"{plain}: no state dict under key 'model' (found: 'w')"
    assert list(models.load_state_dict(models.DCC, plain)) == ["w"]
    mixed = tmp_path / "mixed.pth"
    torch.save({"w": torch.zeros(1), "step": 3}, mixed)
    with pytest.raises(HarnessError) as error:
        models.load_state_dict(models.DCC, mixed)
    assert str(error.value) == f"{mixed}: entry 'step' of the state dict is a int, not a tensor"


def _tiny() -> Any:
    return torch.nn.Sequential(torch.nn.Linear(3, 2), torch.nn.ReLU(), torch.nn.Linear(2, 1))


def test_check_state_dict_loads_a_fitting_state_dict() -> None:
    source, target = _tiny(), _tiny()
    models.check_state_dict(target, source.state_dict(), "tiny.pth")
    assert all(torch.equal(a, b) for a, b in zip(source.state_dict().values(), target.state_dict().values()))


@pytest.mark.parametrize(
    ("change", "problem"),
    [
        (
            lambda s: s.__setitem__("0.weight", torch.zeros(2, 4)),
            "key '0.weight' has shape (2, 4), the network expects (2, 3)",
        ),
        (lambda s: s.pop("2.bias"), "missing key '2.bias' (shape (1,))"),
        (lambda s: s.__setitem__("3.weight", torch.zeros(5)), "unexpected key '3.weight' (shape (5,))"),
        (lambda s: (s.pop("0.bias"), s.pop("2.bias")), "missing key '0.bias' (shape (2,)) (and 1 more)"),
    ],
)
def test_check_state_dict_names_the_first_bad_key(change: Any, problem: str) -> None:
    state = _tiny().state_dict()
    change(state)
    with pytest.raises(HarnessError) as error:
        models.check_state_dict(_tiny(), state, "tiny.pth")
    assert str(error.value) == f"tiny.pth: does not fit the Sequential network: {problem}"


class _Declaring(Policy):
    name = "declaring"
    weights = Weights("declaring", "w.pth", "file:///nowhere/", licence="MIT")

    def act(self, state: Any, ledger: Any) -> Any:
        raise AssertionError("never run")


def test_a_registered_policy_declares_its_weights(data_dir: Path) -> None:
    plugins.register_plugin(SimpleNamespace(register_policies=hookimpl(lambda register: register(_Declaring))), "wp")
    try:
        rows = {row["name"]: row for row in json.loads(harness("models", "list", "--json").stdout)}
    finally:
        plugins.unregister_plugin("wp")
    assert rows["declaring"]["source"] == "file:///nowhere/w.pth" and not rows["declaring"]["fetched"]


def test_declarations_must_be_weights_and_agree(declared: Any) -> None:
    declared(("a", "not weights"))
    with pytest.raises(HarnessError, match=r"^policy a: weights must be a harness.models.Weights, got 'not weights'$"):
        models.declared()
    other = Weights("follower-lite", "other.pth", "file:///x/", licence="MIT")
    declared(("a", FOLLOWER), ("b", other))
    with pytest.raises(HarnessError, match=r"^model 'follower-lite' is declared twice with different weights"):
        models.declared()
    declared(("a", FOLLOWER), ("b", FOLLOWER))
    assert models.declared() == {"follower-lite": FOLLOWER}


def test_a_weights_declaration_checks_its_fields() -> None:
    with pytest.raises(ValueError, match="plain file name"):
        Weights("x", "../w.pth", "file:///x/")
    with pytest.raises(ValueError, match="64 lowercase hex"):
        Weights("x", "w.pth", "file:///x/", sha256="ABC")
    with pytest.raises(ValueError, match="ending in '/'"):
        Weights("x", "w.pth", "file:///x")
    with pytest.raises(ValueError, match="manual"):
        Weights("x", "w.pth", None)
