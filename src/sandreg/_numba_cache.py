"""Where numba keeps the compiled kernels: a place that works for every user.

The kernels are compiled with ``cache=True``.  numba caches them beside their source
(``__pycache__``), else in the user's cache folder (``$XDG_CACHE_HOME/numba`` or
``~/.cache/numba``), and raises at *import* when neither is writable, which is the case for
a non-root user of a read-only install whose HOME cannot be written (a container, a service
account).  :func:`configure` runs before numba is imported (from ``sandreg/__init__.py``) and,
only when both are unusable, points ``NUMBA_CACHE_DIR`` at a private folder under the
temporary directory; when no folder at all can be written, sandreg's kernels are compiled
without a cache.  A ``NUMBA_CACHE_DIR`` that
the user set is kept when it is writable.
"""

from __future__ import annotations

import os
import stat
import sys
import tempfile
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
_DISABLED = False


def _usable(folder: Path) -> bool:
    """What numba itself asks of a cache folder: it can be made and written to."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except (OSError, ValueError):
        return False
    return True


def _source_folders() -> list[Path]:
    """The package's folders that hold Python files (where a kernel may live)."""
    found = []
    for root, dirs, files in os.walk(PACKAGE):
        dirs[:] = [d for d in dirs if d != "__pycache__" and not d.startswith(".")]
        if any(f.endswith(".py") for f in files):
            found.append(Path(root))
    return found


def _user_wide() -> Path:
    """numba's own user-wide cache folder (``numba.misc.appdirs``, without importing it)."""
    if sys.platform == "darwin":
        return Path("~/Library/Caches/numba").expanduser()
    if sys.platform == "win32":
        return Path(os.environ.get("LOCALAPPDATA", "~")).expanduser() / "numba"
    return Path(os.environ.get("XDG_CACHE_HOME") or Path("~/.cache").expanduser()) / "numba"


def _private_temp() -> Path | None:
    """``<tmp>/sandreg-numba-<uid>``, made 0700 and ours (never a folder another user made)."""
    try:
        base = Path(tempfile.gettempdir())
    except OSError:
        return None
    uid = os.getuid() if hasattr(os, "getuid") else 0
    folder = base / f"sandreg-numba-{uid}"
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
        st = folder.lstat()
    except OSError:
        return None
    if not stat.S_ISDIR(st.st_mode) or (hasattr(os, "getuid") and st.st_uid != uid):
        return None
    return folder if _usable(folder) else None


def _disable_sandreg_caching() -> None:
    """No folder can be written: compile sandreg's kernels without a cache (others keep
    numba's behaviour)."""
    global _DISABLED
    from numba.core.dispatcher import Dispatcher

    original = Dispatcher.enable_caching

    def enable_caching(self: Dispatcher) -> None:
        module = getattr(self.py_func, "__module__", "") or ""
        if module == "sandreg" or module.startswith("sandreg."):
            return
        original(self)

    Dispatcher.enable_caching = enable_caching  # type: ignore[method-assign]
    _DISABLED = True


def _set_cache_dir(folder: Path) -> None:
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    config = sys.modules.get("numba.core.config")
    if config is not None:  # numba was imported before sandreg: it read the old value
        config.CACHE_DIR = str(folder)  # type: ignore[attr-defined]


def configure() -> str:
    """Make sure numba can cache (or skip caching) sandreg's kernels; returns what was
    chosen: ``"user"`` (a NUMBA_CACHE_DIR given), ``"in-tree"``, ``"user-wide"``,
    ``"temp"`` or ``"none"``."""
    given = os.environ.get("NUMBA_CACHE_DIR")
    if given and _usable(Path(given)):
        return "user"
    # an unusable NUMBA_CACHE_DIR is passed over by numba, as these two are in turn
    if all(_usable(d / "__pycache__") for d in _source_folders()):
        return "in-tree"
    if _usable(_user_wide()):
        return "user-wide"
    folder = _private_temp()
    if folder is not None:
        _set_cache_dir(folder)
        return "temp"
    os.environ.pop("NUMBA_CACHE_DIR", None)
    config = sys.modules.get("numba.core.config")
    if config is not None:
        config.CACHE_DIR = ""  # type: ignore[attr-defined]
    _disable_sandreg_caching()
    return "none"
