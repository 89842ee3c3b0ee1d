"""The compiled kernels' on-disk cache is keyed by every kernel source (coaster_mj.jit):
numba alone checks a cached kernel against its own file only, so a kernel calling a changed
kernel of another module would run stale machine code."""

from __future__ import annotations

from numba.core import config as numba_config

from coaster_mj import jit


def _tree(root):
    (root / "sim").mkdir(parents=True)
    (root / "jit.py").write_text("def njit(f): return f\n")
    (root / "sim" / "friction.py").write_text("from coaster_mj.jit import njit\n\n@njit\ndef mu(v): return 0.01\n")
    (root / "sim" / "loop.py").write_text("from coaster_mj.jit import njit\nfrom .friction import mu\n")
    (root / "report.py").write_text("def render(): pass\n")
    return root


def test_a_callee_change_moves_the_cache(tmp_path):
    root = _tree(tmp_path / "coaster_mj")
    assert [p.name for p in jit.kernel_sources(root)] == ["jit.py", "friction.py", "loop.py"]
    before = jit.kernel_cache_dir(root, base=tmp_path / "cache")
    assert before.parent == tmp_path / "cache" and before.name.startswith("kernels-")
    (root / "report.py").write_text("def render(): return 1\n")     # no kernel in it
    assert jit.kernel_cache_dir(root, base=tmp_path / "cache") == before
    (root / "sim" / "friction.py").write_text("from coaster_mj.jit import njit\n\n@njit\ndef mu(v): return 0.02\n")
    assert jit.kernel_cache_dir(root, base=tmp_path / "cache") != before


def test_numba_uses_the_keyed_directory(monkeypatch, tmp_path):
    assert numba_config.CACHE_DIR == str(jit.kernel_cache_dir())
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    assert jit.kernel_cache_dir().parent == tmp_path       # a user's NUMBA_CACHE_DIR stays the base
