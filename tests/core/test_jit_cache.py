"""delta_core.jit's cache: editing a compiled callee in another file recompiles the cached caller.

A throw-away package of two files (callee, caller) is imported in fresh
interpreters: with plain ``numba.njit(cache=True)`` the caller keeps running the
old callee after the edit (the stale cache this helper exists for); with
``delta_core.jit.njit(cache=True)`` it runs the new one, and an unchanged tree
loads from the cache (no recompilation).
"""
from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from delta_core.jit import HAVE_NUMBA, compiled_sources, group_stamp

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="needs numba (pip install numba)")

CALLER = """
from {imp} import njit
from .callee import f

@njit(cache=True)
def g(x):
    return f(x) + 1.0
"""
RUN = ("import sys; sys.path[:0] = [{root!r}, {tmp!r}]; import pkg.caller as c; "
       "print(c.g(1.0), len(c.g.stats.cache_hits))")


def _package(tmp: Path, imp: str, value: float) -> None:
    pkg = tmp / "pkg"
    pkg.mkdir(exist_ok=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "caller.py").write_text(CALLER.format(imp=imp))
    _callee(tmp, imp, value)


def _callee(tmp: Path, imp: str, value: float) -> None:
    (tmp / "pkg" / "callee.py").write_text(textwrap.dedent(f"""
        from {imp} import njit

        @njit(cache=True)
        def f(x):
            return x * {value!r}
        """))


def _run(tmp: Path) -> tuple:
    out = subprocess.run([sys.executable, "-c", RUN.format(root=str(ROOT), tmp=str(tmp))], capture_output=True,
                         text=True, timeout=120, check=True).stdout.split()
    return float(out[0]), int(out[1])


@pytest.mark.parametrize("imp,fresh", [("delta_core.jit", True), ("numba", False)])
def test_editing_a_callee_recompiles_the_cached_caller(tmp_path, imp, fresh):
    _package(tmp_path, imp, 2.0)
    assert _run(tmp_path) == (3.0, 0)                 # compiled and cached
    _callee(tmp_path, imp, 5.0)                      # edit the callee only
    got, hits = _run(tmp_path)
    if fresh:
        assert (got, hits) == (6.0, 0)               # recompiled against the new callee
        assert _run(tmp_path) == (6.0, 1)            # and cached again: the next run loads it
    else:
        assert (got, hits) == (3.0, 1)               # numba's own stamp: the stale caller, from its cache


def test_the_stamp_covers_exactly_the_compiled_modules():
    files = {p.relative_to(ROOT).as_posix() for p in compiled_sources(ROOT / "delta_core")}
    for f in ("delta_core/jit.py", "delta_core/dynamics/compiled.py", "delta_core/sim/batch_kernel.py",
              "delta_core/sim/compiled_loop.py", "delta_core/dynamics/compiled_id.py"):
        assert f in files
    assert "delta_core/robot.py" not in files
    assert group_stamp(ROOT / "delta_core" / "sim" / "batch_kernel.py") == group_stamp(
        ROOT / "delta_core" / "dynamics" / "compiled.py")


def _constants_imported(src: Path, root: Path):
    """(module file, NAME) for every UPPER_CASE name a module imports relatively from its own package."""
    import ast
    tree = ast.parse(src.read_text())
    for node in ast.walk(tree):
        if not (isinstance(node, ast.ImportFrom) and node.level):
            continue
        base = src.parent
        for _ in range(node.level - 1):
            base = base.parent
        target = base.joinpath(*(node.module or "").split("."))
        target = target / "__init__.py" if target.is_dir() else target.with_suffix(".py")
        for alias in node.names:
            if alias.name.isupper() and target.exists():
                yield target, alias.name


@pytest.mark.parametrize("package", ["delta_core", "hardware"])
def test_constants_read_by_compiled_code_live_in_the_compiled_group(package):
    """numba freezes imported numbers at compile time: their module's edits must invalidate the cache."""
    import importlib
    root = ROOT / package

    def number(mod: Path, name: str) -> bool:
        dotted = ".".join(mod.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        return isinstance(getattr(importlib.import_module(dotted), name), (int, float))

    group = set(compiled_sources(root))
    outside = [f"{src.relative_to(ROOT)} imports {name} from {mod.relative_to(ROOT)}"
               for src in group for mod, name in _constants_imported(src, root)
               if mod not in group and number(mod, name)]
    assert not outside, "constants of compiled code outside the stamped group: " + "; ".join(outside)
