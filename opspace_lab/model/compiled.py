"""numba's on-disk cache, kept in step with the sources it was compiled from.

numba keys a cached function on its own file only: a compiled law that inlines a helper of another file (the
laws inline control.linalg, model.dynamics, ...) would keep running the old helper after that file is edited.
`refresh(module, *others)` hashes the sources of `module` and the modules it compiles in; where the hash differs
from the one stamped at the last refresh, every cached function of `module` is dropped (recompiled at its next
call) and the new hash stamped. A module calls it once, when it is imported.
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path
from types import ModuleType

STAMP = "sources.sha256"


def _source(mod: ModuleType) -> bytes:
    """The bytes of a module's source file (every module refresh hashes is one of the lab's, from a file)."""
    assert mod.__file__ is not None, f"{mod.__name__} has no source file"
    return Path(mod.__file__).read_bytes()


def refresh(module: str, *others: str) -> bool:
    """Drop module's cached compiled functions if its sources or those of `others` changed since the last refresh
    (True then). A cache that cannot be read or written (a read-only install) is left to numba."""
    from numba.core.registry import CPUDispatcher

    mods = [sys.modules[name] for name in (module, *others)]
    digest = hashlib.sha256(b"".join(_source(m) for m in mods)).hexdigest()
    cached = [f for f in vars(mods[0]).values()
              if isinstance(f, CPUDispatcher) and f.__module__ == module and f._cache.cache_path]
    if not cached:
        return False
    stamp = Path(cached[0]._cache.cache_path) / f"{module.rsplit('.', 1)[-1]}.{STAMP}"
    try:
        if stamp.exists() and stamp.read_text() == digest:
            return False
        for f in cached:
            f._cache.flush()
        stamp.write_text(digest)
    except OSError:
        return False
    return True
