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


# -- the reference step: the compiled functions run as the Python they are written in ---------------------------
# Every @njit function of the lab is plain Python and numpy under its decorator (`py_func`). use_reference() puts
# those in place of the compiled dispatchers, in every loaded module of the lab (a module's globals are where its
# functions, compiled or not, find each other), so that nothing is compiled: a cold cache runs the step at once,
# slower than compiled (control/numpy_forms.py does the heaviest parts in numpy), while it is built (run.step).
# use_compiled() puts the dispatchers back. The arrays the step reads and writes are the same either way (their
# owners preallocate them), so a run switched between the two goes on from the same state: the switch is
# bumpless. numba's three memory casts, the only parts of a kernel that are not Python, get Python forms here.

COMPILED, REFERENCE = "compiled", "reference"
_state: dict = {"mode": COMPILED}  # the mode; what use_reference replaced: "dispatchers", "casts"
_VIEWS: dict = {}  # (address, shape, order) -> the numpy view of that memory (an address table's arrays are fixed)
MAX_VIEWS = 4096  # views kept before the table is emptied (each rebind of a run gives new addresses)


def _view(address, shape, order: str):
    import ctypes
    import math

    import numpy as np

    dims = (int(shape),) if isinstance(shape, (int, np.integer)) else tuple(int(s) for s in shape)
    if len(_VIEWS) >= MAX_VIEWS:
        _VIEWS.clear()
    memory = (ctypes.c_double * math.prod(dims)).from_address(int(address))
    view = np.frombuffer(memory, np.float64).reshape(dims, order=order)  # type: ignore[call-overload]
    _VIEWS[(address, shape, order)] = view
    return view


def _carray(address, shape, dtype=None):
    """numba.carray in Python: the C-ordered float64 array at an address (every array the lab casts is one)."""
    view = _VIEWS.get((address, shape, "C"))
    return view if view is not None else _view(address, shape, "C")


def _farray(address, shape, dtype=None):
    """numba.farray in Python: the Fortran-ordered float64 array at an address."""
    view = _VIEWS.get((address, shape, "F"))
    return view if view is not None else _view(address, shape, "F")


def _pointer(address):
    """control.work.pointer in Python: the address itself (_carray takes it as a number)."""
    return address


_FORMS: dict = {}  # a compiled dispatcher -> its numpy form in the reference step (numpy_form)


def numpy_form(dispatcher):
    """Register the decorated function as `dispatcher`'s form in the reference step: the same result by whole-array
    numpy calls, where the kernel's element loops would cost about 0.1 us an element as Python (control/
    numpy_forms.py; a test checks each against its kernel)."""
    def register(fn):
        _FORMS[dispatcher] = fn
        return fn
    return register


def _lab_modules() -> list[ModuleType]:
    return [m for name, m in list(sys.modules.items()) if name.startswith("opspace_lab.") and m is not None]


def use_reference() -> None:
    """Run every compiled function of the loaded lab as its Python (see above); modules imported later find the
    Python forms too (they import names from modules changed here)."""
    import numba
    from numba.core.extending import _Intrinsic
    from numba.core.registry import CPUDispatcher

    casts = {id(numba.carray): _carray, id(numba.farray): _farray}
    replaced = _state.setdefault("dispatchers", {})  # id(what stands in) -> (it, the dispatcher)
    for mod in _lab_modules():
        for name, value in list(vars(mod).items()):
            if isinstance(value, CPUDispatcher):
                python = _FORMS.get(value, value.py_func)
                replaced[id(python)] = (python, value)
                setattr(mod, name, python)
            elif id(value) in casts:
                _state.setdefault("casts", {})[(mod.__name__, name)] = value
                setattr(mod, name, casts[id(value)])
            elif isinstance(value, _Intrinsic):
                if name != "pointer":
                    raise TypeError(f"{mod.__name__}.{name} is a numba intrinsic without a Python form: give it "
                                    "one in model.compiled, or the reference step cannot run it")
                _state.setdefault("casts", {})[(mod.__name__, name)] = value
                setattr(mod, name, _pointer)
    _state["mode"] = REFERENCE


def use_compiled() -> None:
    """Put the compiled dispatchers (and numba's casts) back wherever use_reference put a Python form."""
    replaced, casts = _state.get("dispatchers", {}), _state.get("casts", {})
    for mod in _lab_modules():
        for name, value in list(vars(mod).items()):
            if id(value) in replaced and value is replaced[id(value)][0]:
                setattr(mod, name, replaced[id(value)][1])
            elif (mod.__name__, name) in casts:
                setattr(mod, name, casts[(mod.__name__, name)])
    _state["mode"] = COMPILED
    _VIEWS.clear()


def running() -> str:
    """COMPILED or REFERENCE: what this process's step runs now."""
    return _state["mode"]
