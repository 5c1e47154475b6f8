"""The compiled-code cache is keyed by the sources: an edit anywhere in the package (numba
itself only checks the defining file) gives a new cache directory, old ones are pruned,
and a user's NUMBA_CACHE_DIR wins."""

from __future__ import annotations

import os
from pathlib import Path

import numba.core.config as numba_config
import pytest

from tiltcli._runtime import cache as NC


def _package(root: Path) -> Path:
    pkg = root / "pkg"
    (pkg / "physics").mkdir(parents=True)
    (pkg / "__init__.py").write_text("x = 1\n")
    (pkg / "physics" / "aero.py").write_text("def lift():\n    return 1.0\n")
    return pkg


def test_hash_follows_any_source_edit_and_rename(tmp_path: Path):
    pkg = _package(tmp_path)
    first = NC.source_hash(pkg)
    assert NC.source_hash(pkg) == first
    aero = pkg / "physics" / "aero.py"
    aero.write_text("def lift():\n    return 2.0\n")  # a physics edit elsewhere
    edited = NC.source_hash(pkg)
    assert edited != first
    aero.rename(pkg / "physics" / "aero2.py")
    renamed = NC.source_hash(pkg)
    assert renamed not in (first, edited)
    (pkg / "cli").mkdir()
    (pkg / "cli" / "main.py").write_text("print('help')\n")  # no compiled code: no recompile
    assert NC.source_hash(pkg) == renamed


@pytest.fixture
def restore_numba_cache_dir():
    saved_env = os.environ.get("NUMBA_CACHE_DIR")
    saved_cfg = numba_config.CACHE_DIR
    yield
    if saved_env is None:
        os.environ.pop("NUMBA_CACHE_DIR", None)
    else:
        os.environ["NUMBA_CACHE_DIR"] = saved_env
    numba_config.CACHE_DIR = saved_cfg


def test_configure_points_numba_at_a_per_version_directory_and_prunes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, restore_numba_cache_dir: None
):
    pkg = _package(tmp_path)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    base = tmp_path / "cache" / "tiltcli"
    for i in range(6):  # caches of older source versions, oldest first
        old = base / f"numba-old{i}"
        old.mkdir(parents=True)
        os.utime(old, (1_000_000 + i, 1_000_000 + i))
    target = NC.configure(pkg)
    assert target == base / f"numba-{NC.source_hash(pkg)}" and target.is_dir()
    assert os.environ["NUMBA_CACHE_DIR"] == str(target) == numba_config.CACHE_DIR  # type: ignore[attr-defined]
    kept = sorted(d.name for d in base.iterdir())
    assert len(kept) == NC.KEEP and target.name in kept
    assert {"numba-old5", "numba-old4", "numba-old3"} < set(kept)  # the most recent


def test_user_cache_dir_wins(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, restore_numba_cache_dir: None
):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    assert NC.configure(_package(tmp_path)) is None
    assert os.environ["NUMBA_CACHE_DIR"] == str(tmp_path / "mine")


def test_every_module_with_numba_code_is_hashed():
    """Compiled code outside the hashed modules would be cached without its sources."""
    import tiltcli

    root = Path(tiltcli.__file__).parent
    for path in root.rglob("*.py"):
        text = path.read_text(encoding="utf-8")
        if "@njit" in text or "@hot" in text:
            assert path.relative_to(root).parts[0] in NC.COMPILED, path
