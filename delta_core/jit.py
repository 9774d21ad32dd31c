"""numba's ``njit`` with a cache that notices edits in callees, or a no-op stand-in where numba is missing.

The one place that decides whether compiled code is available (``HAVE_NUMBA``);
``dynamics.backend`` decides, once per model object, which route to take.

Why a cache of our own: numba's on-disk cache (``cache=True``) stamps each
function's entry with a hash of *its own* source file only.  A compiled
function inlines the compiled functions it calls from other files, so after
an edit of a callee (say ``dynamics/compiled.py``) the cached caller (say
``sim/batch_kernel.py``) would silently run the old callee.  Here the stamp of
every cached function of a package is the hash of all the package's compiled
modules (every ``.py`` file of the top-level package that mentions ``njit``):
an edit of any of them recompiles all of them on their next first call.  The
cost is paid by developers only: after an edit, the first run recompiles every
kernel of the package (~1 min on a 2-core machine) instead of the edited file's
alone.  Compiled code may read module constants only from such modules (numba
freezes globals at compile time), which holds as long as the constants live
next to the compiled functions that use them.
"""
from __future__ import annotations

import hashlib
import os
from functools import lru_cache
from pathlib import Path

try:  # numba is a core dependency, but keep the suite usable where it is missing
    import numba
    from numba.core import caching as _caching
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    HAVE_NUMBA = False

MARK = "njit"          # a module that compiles code mentions it (it imports njit from here)


def package_root(py_file) -> Path:
    """The top-level package directory of a source file (the highest parent with an ``__init__.py``)."""
    d = Path(py_file).resolve().parent
    while (d.parent / "__init__.py").exists():
        d = d.parent
    return d


def compiled_sources(root) -> tuple:
    """The package's compiled modules under ``root``: every ``.py`` file that mentions ``njit``, sorted."""
    return _sources(str(root))


@lru_cache(maxsize=None)
def _sources(root: str) -> tuple:
    # once per process: every cached function asks at decoration time
    out = []
    for f in sorted(Path(root).rglob("*.py")):
        try:
            if MARK in f.read_text(encoding="utf-8", errors="replace"):
                out.append(f)
        except OSError:
            continue
    return tuple(out)


def group_stamp(py_file) -> str:
    """Hash of the contents of every compiled module of ``py_file``'s package (see the module docstring)."""
    root = package_root(py_file)
    files = compiled_sources(root)
    # (path, mtime, size) in the key: a file edited while the process runs is hashed anew
    return _hash(str(root), tuple((str(f), *_stat(f)) for f in files))


def _stat(f):
    st = os.stat(f)
    return st.st_mtime_ns, st.st_size


@lru_cache(maxsize=None)
def _hash(root, files) -> str:
    h = hashlib.sha256()
    for path, _, _ in files:
        h.update(os.path.relpath(path, root).encode())
        h.update(Path(path).read_bytes())
    return h.hexdigest()


if HAVE_NUMBA:
    class _GroupStamp:
        """A locator mixin: the source stamp is the package's compiled-modules hash, not one file's."""

        def get_source_stamp(self):
            return ("delta_core.jit group", group_stamp(self._py_file))

    class _InTree(_GroupStamp, _caching.InTreeCacheLocator):
        pass

    class _UserWide(_GroupStamp, _caching.UserWideCacheLocator):
        pass

    class _UserProvided(_GroupStamp, _caching.UserProvidedCacheLocator):
        pass

    class _GroupCacheImpl(_caching.CompileResultCacheImpl):
        # numba's own order: NUMBA_CACHE_DIR, then __pycache__ next to the source, then the user's cache
        _locator_classes = [_UserProvided, _InTree, _UserWide]

    class GroupCache(_caching.FunctionCache):
        """numba's per-function cache with the group stamp."""

        _impl_class = _GroupCacheImpl


def njit(*args, **kwargs):
    """``numba.njit`` (same arguments); ``cache=True`` uses the group-stamped cache (``GroupCache``).

    Without numba: the function itself (the callers then take the numpy routes).
    """
    if not HAVE_NUMBA:  # pragma: no cover
        return (lambda f: f) if not (args and callable(args[0])) else args[0]
    cache = kwargs.pop("cache", False)

    def wrap(f):
        disp = numba.njit(**kwargs)(f)
        if cache:
            disp._cache = GroupCache(disp.py_func)   # what Dispatcher.enable_caching does, with our stamp
        return disp

    if args and callable(args[0]):
        return wrap(args[0])
    if args:   # numba.njit(signature) compiles at decoration, before a cache could be attached
        raise TypeError("delta_core.jit.njit takes no signature: the types are inferred at the first call")
    return wrap

__all__ = ["HAVE_NUMBA", "njit", "group_stamp", "compiled_sources", "package_root"]
