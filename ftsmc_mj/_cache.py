"""Where ftsmc_mj keeps compiled code: ``$FTSMC_MJ_CACHE`` or ``~/.cache/ftsmc_mj``.

Two things live there: the C callback (``native``) and numba's compiled kernels. numba's own
cache checks only the modification time of the file a function is defined in, so after an
edit or an upgrade that changes ``hydro.py`` but not ``sim.py``, ``sim._run_chunk`` would
load machine code with the *old* ``hydro`` functions inlined: stale, silently wrong numbers
(seen here when making the kernels allocation-free). ``install_numba_locator`` makes the
package's kernels cache under a directory named by a hash of all the package's sources, so
any source change starts a fresh cache. It uses numba's cache-locator hook
(``CacheImpl._locator_classes``); if a numba version lacks it, numba's default applies.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent


def cache_dir() -> Path:
    base = os.environ.get("FTSMC_MJ_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "ftsmc_mj")
    return Path(base)


def sources_hash() -> str:
    """sha1 over every ``.py`` and ``.c`` file of the package (names and contents)."""
    h = hashlib.sha1()
    for p in sorted(PACKAGE_DIR.rglob("*")):
        if p.suffix in (".py", ".c") and "__pycache__" not in p.parts:
            h.update(str(p.relative_to(PACKAGE_DIR)).encode())
            h.update(p.read_bytes())
    return h.hexdigest()[:16]


def install_numba_locator() -> Path | None:
    """Send the package's numba cache to ``cache_dir()/numba-<sources hash>``; returns it."""
    try:
        from numba.core import caching
        base_cls = caching._CacheLocator
        mixin = caching._SourceFileBackedLocatorMixin
        impl = caching.CacheImpl
    except (ImportError, AttributeError):  # pragma: no cover - other numba internals
        return None
    path = cache_dir() / f"numba-{sources_hash()}"
    if any(getattr(c, "_ftsmc_path", None) for c in impl._locator_classes):
        return path

    class _Locator(mixin, base_cls):
        _ftsmc_path = str(path)

        def __init__(self, py_func, py_file):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = os.path.join(self._ftsmc_path, Path(py_file).stem)

        def get_cache_path(self):
            return self._cache_path

        @classmethod
        def from_function(cls, py_func, py_file):
            try:
                inside = Path(py_file).resolve().is_relative_to(PACKAGE_DIR)
            except (OSError, ValueError):
                return None
            if not inside:
                return None
            return super().from_function(py_func, py_file)

    impl._locator_classes.insert(0, _Locator)
    try:
        path.mkdir(parents=True, exist_ok=True)
        os.utime(path)  # "in use": pruning goes by this time
    except OSError:
        pass
    _prune(path)
    return path


def _prune(current: Path, keep: int = 8, min_age_s: float = 86400.0) -> None:
    """Remove kernel caches of older source versions: all but the ``keep`` newest, and only
    those untouched for a day (another checkout may be using one right now)."""
    import shutil
    import time
    try:
        dirs = sorted((p for p in current.parent.glob("numba-*") if p != current),
                      key=lambda p: p.stat().st_mtime, reverse=True)
        for p in dirs[keep:]:
            if time.time() - p.stat().st_mtime > min_age_s:
                shutil.rmtree(p, ignore_errors=True)
    except OSError:
        pass


def kernels_cached() -> bool:
    """Whether this source version's simulation kernels are compiled already (numba's index
    files of ``sim`` exist in the cache): if not, the first run compiles them (~30-60 s)."""
    d = cache_dir() / f"numba-{sources_hash()}" / "sim"
    try:
        return any(d.glob("*_run_chunk*.nbi"))
    except OSError:
        return False


def version() -> str:
    """The installed ftsmc-mj version (``0.1.0+src`` in a checkout without install)."""
    from importlib import metadata
    try:
        return metadata.version("ftsmc-mj")
    except metadata.PackageNotFoundError:
        return "0.1.0+src"
