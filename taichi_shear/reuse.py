"""Engines reused within a process, so that Taichi compiles a configuration once per process.

Why: Taichi compiles the kernels of a ``@ti.data_oriented`` object per object, and its offline
cache keys a compiled kernel on the identity of the fields it touches (their SNode ids, which
only ever grow in a process).  So every new engine is compiled again: measured here
(docs/benchmarks.md), a second 412-sphere engine of the very same configuration
in one process took 15.6 s to set up with an empty offline cache (25.2 s for the first), and
an engine that was allocated after one more unrelated field missed the offline cache a
previous process had filled (22.2 s against 4.7 s).  A sweep's worker that runs case after
case, and the test suite, compiled every engine from scratch on a clean machine.

What: :func:`make` builds an engine through the field makers below, which record its fields
in order.  When its simulation is gone (nothing but this module refers to the object), a later
:func:`make` with the same ``key`` takes the object again: every field is set to zero (what a
new allocation holds), and the class's own ``__init__`` runs again on the object, its field
makers handing back the same fields, so that every attribute and every value written at set-up
is what a new engine would hold.  The object's compiled kernels then apply unchanged.  It is
used only if its configuration (every attribute that is not a field, the fields' shapes and
types, the kernel modules' constants) is the one it was compiled with; otherwise it is
dropped and a new engine is built.  tests/test_reuse.py checks that a reused engine's
trajectory equals a new one's bit for bit.

Outside :func:`make` the field makers are plain ``ti.field`` and friends.
"""

from __future__ import annotations

import gc
import sys
import warnings
from contextlib import contextmanager

import numpy as np
import taichi as ti

from .oriented import data_oriented

MAX_KEPT = 8
"""Objects kept for reuse at most (the oldest free one is dropped beyond it).  Keeping one
costs no memory: Taichi 1.7 never frees a field (a process that allocated and dropped a
160 MB field four times grew by 153 MB each time, measured here), so a reused engine saves
its fields' memory as well as its compile."""

_kept: list[list] = []  # [key, object, configuration]
_recording: dict | None = None  # {"made": [...], "reuse": [...] or None} while make() builds


class FieldMismatch(RuntimeError):
    """The engine asked for a field unlike the one it was built with."""


# ------------------------------------------------------------------ field makers
def field(dtype, shape):
    """``ti.field(dtype, shape)``, or the same field again while an engine is rebuilt."""
    return _field(("scalar", str(dtype), _shape(shape)), lambda: ti.field(dtype, shape))


def vector(n: int, dtype, shape):
    """``ti.Vector.field(n, dtype, shape)``, or the same field again (see :func:`field`)."""
    return _field(("vector", n, str(dtype), _shape(shape)), lambda: ti.Vector.field(n, dtype, shape))


def matrix(n: int, m: int, dtype, shape):
    """``ti.Matrix.field(n, m, dtype, shape)``, or the same field again (see :func:`field`)."""
    return _field(("matrix", n, m, str(dtype), _shape(shape)),
                  lambda: ti.Matrix.field(n, m, dtype, shape))


def struct(members: dict, shape):
    """``ti.Struct.field(members, shape=shape)``, or the same field again (see :func:`field`)."""
    desc = ("struct", tuple((k, str(v)) for k, v in members.items()), _shape(shape))
    return _field(desc, lambda: ti.Struct.field(members, shape=shape))


def _shape(shape) -> tuple:
    return (int(shape),) if isinstance(shape, (int, np.integer)) else tuple(int(s) for s in shape)


def _field(desc: tuple, new):
    rec = _recording
    if rec is None:
        return new()
    if rec["reuse"] is not None:
        if not rec["reuse"]:
            raise FieldMismatch(f"a field more than it was built with: {desc}")
        old_desc, f = rec["reuse"].pop(0)
        if old_desc != desc:
            raise FieldMismatch(f"field {desc} where it was built with {old_desc}")
    else:
        f = new()
    rec["made"].append((desc, f))
    return f


# ------------------------------------------------------------------ the zeroing kernel
@data_oriented
class _Zeroer:
    """One kernel that sets every field of one engine to zero."""

    def __init__(self, fields: list):
        flat = []
        for f in fields:
            if isinstance(f, ti.StructField):
                flat += [f.get_member_field(k) for k in f.keys]
            else:
                flat.append(f)
        self.fields = flat
        self.kinds = [f.ndim if isinstance(f, ti.MatrixField) else 0 for f in flat]

    @ti.kernel
    def zero(self):
        for k in ti.static(range(len(self.fields))):
            f = ti.static(self.fields[k])
            for idx in ti.grouped(f):
                if ti.static(self.kinds[k] == 2):
                    f[idx] = ti.Matrix.zero(f.dtype, f.n, f.m)
                elif ti.static(self.kinds[k] == 1):
                    f[idx] = ti.Vector.zero(f.dtype, f.n)
                else:
                    f[idx] = ti.cast(0, f.dtype)


# ------------------------------------------------------------------ configuration
def configuration(obj, skip: tuple = ()) -> tuple:
    """Everything about ``obj`` a compiled kernel can depend on besides the kernel modules'
    constants (those are in :func:`make`'s key): its attributes that are not fields (numbers,
    strings, tuples, arrays by value, Taichi vectors by value, the parts that are data-oriented
    objects, recursively; the fields' shapes and types are checked by their makers).
    ``skip``: attributes that only Python reads (documented by the class as ``PER_RUN``)."""
    return _value(obj, skip)


def _value(v, skip=frozenset()):
    if isinstance(v, (ti.Field, ti.lang.snode.SNode)):
        return "field"
    if isinstance(v, (bool, int, float, str, type(None))):
        return v
    if isinstance(v, (tuple, list)):
        return tuple(_value(x) for x in v)
    if isinstance(v, dict):
        return tuple(sorted((k, _value(x)) for k, x in v.items()))
    if isinstance(v, np.ndarray):
        return ("array", v.dtype.str, v.shape, v.tobytes())
    if isinstance(v, ti.Matrix):
        return ("matrix", tuple(np.asarray(v.to_numpy()).ravel().tolist()))
    if isinstance(v, np.generic):
        return v.item()
    if type(v).__name__ == "DataType":
        return ("dtype", str(v))
    if hasattr(type(v), "_data_oriented"):
        skip = set(skip) | set(getattr(type(v), "PER_RUN", ())) | {"_reuse"}
        return (type(v).__qualname__,) + tuple(
            (k, _value(x)) for k, x in sorted(vars(v).items()) if k not in skip)
    return ("other", type(v).__qualname__, repr(v))


KERNEL_MODULES = ("contact", "device_measure", "engine", "forces", "integrate", "neighbors",
                  "ordering", "space", "state", "team", "units", "walls")
"""The package's modules whose constants the kernels read."""


def _module_constants() -> tuple:
    """The upper-case numbers and flags of the modules the kernels are made of (a kernel reads
    them as constants; a test that patches one gets a new engine)."""
    import importlib

    out = []
    for name in KERNEL_MODULES:
        mod = importlib.import_module(f"taichi_shear.{name}")
        out += [(name, k, v) for k, v in sorted(vars(mod).items())
                if k.isupper() and isinstance(v, (bool, int, float, str))]
    return tuple(out)


# ------------------------------------------------------------------ make
@contextmanager
def _record(reuse):
    global _recording
    outer, _recording = _recording, {"made": [], "reuse": reuse}
    try:
        yield _recording
    finally:
        _recording = outer


def make(cls, key, *args, **kwargs):
    """An object of ``cls`` built from (args, kwargs): a kept one whose simulation is gone, set
    up again, if one with this ``key`` (a hashable summary of the arguments that fix the
    compiled code) and the same configuration exists; else a new one, kept for later."""
    key = (cls.__qualname__, key, _module_constants())
    for entry in list(_kept):
        if entry[0] != key or not _free(entry):
            continue
        obj = entry[1]
        _kept.remove(entry)
        if _rebuild(obj, cls, args, kwargs) and configuration(obj, cls.PER_RUN) == entry[2]:
            _kept.append([key, obj, entry[2]])
            return obj
        # a configuration unlike its kernels' (or a field unlike its own): never used again
    obj = cls.__new__(cls)
    with _record(None) as rec:
        cls.__init__(obj, *args, **kwargs)
    obj._reuse = {"fields": rec["made"], "zeroer": None}
    _keep([key, obj, configuration(obj, cls.PER_RUN)])
    return obj


def _rebuild(obj, cls, args, kwargs) -> bool:
    state = obj._reuse
    if state["zeroer"] is None:
        state["zeroer"] = _Zeroer([f for _, f in state["fields"]])
    with warnings.catch_warnings():  # one statement a field, unrolled on purpose
        warnings.filterwarnings("ignore", message="You are unrolling more than")
        state["zeroer"].zero()
    try:
        with _record(list(state["fields"])) as rec:
            cls.__init__(obj, *args, **kwargs)
    except FieldMismatch:
        return False
    if rec["reuse"]:
        return False  # fewer fields than it was built with
    obj._reuse = state
    return True


def _free(entry) -> bool:
    """Whether nothing refers to the entry's object but the kept list and other kept objects
    that are free themselves (a kept device sampler holds its engine: while the sampler's
    measurements are alive, its engine is not free either).  A simulation's references go in
    cycles: collected here when needed."""
    if _unheld(entry):
        return True
    gc.collect()
    return _unheld(entry)


def _unheld(entry) -> bool:
    # no local name may bind the object: each would count in its reference count
    held = 0
    for other in _kept:
        if other is entry:
            continue
        n = sum(1 for v in vars(other[1]).values() if v is entry[1])
        if n:
            if sys.getrefcount(other[1]) > 2:  # its list slot, getrefcount's argument
                return False  # the holder is in use (or held itself: not taken either)
            held += n
    return sys.getrefcount(entry[1]) - held <= 2  # its list slot, getrefcount's argument


def _keep(entry) -> None:
    _kept.append(entry)
    while len(_kept) > MAX_KEPT:
        free = [e for e in _kept if _unheld(e)]
        _kept.remove(free[0] if free else _kept[0])


def forget() -> None:
    """Drop every kept engine (Taichi is being initialised again: their fields are gone)."""
    _kept.clear()
