"""taichi_shear.oriented.data_oriented: the package's data-oriented classes read their instance
attributes without Taichi's per-class lookup, and every read gives what Taichi's own
``__getattribute__`` gives (the same object for instance attributes, methods and properties;
kernels bound by Taichi, compiling and running as under ``ti.data_oriented``)."""

import numpy as np
import taichi as ti

from taichi_shear import backend
from taichi_shear.engine import Engine
from taichi_shear.oriented import data_oriented


@data_oriented
class Part:
    SCALE = 2.0

    def __init__(self, n):
        self.n = n
        self.a = ti.field(ti.f64, n)
        self.table = np.arange(n)

    @ti.kernel
    def fill(self, k: ti.f64):
        for i in range(self.n):
            self.a[i] = k * i * self.SCALE

    def total(self) -> float:
        return float(self.a.to_numpy().sum())

    @property
    def size(self) -> int:
        return self.n


@data_oriented
class Whole(Part):
    """Two data-oriented classes in the MRO, as the engine's parts are."""

    def __init__(self, n):
        super().__init__(n)
        self.part = Part(n)

    @ti.kernel
    def copy_in(self):
        for i in range(self.n):
            self.a[i] = self.part.a[i] + 1.0


def test_reads_equal_taichis_own():
    backend.init("cpu", "f64")
    w = Whole(8)
    taichi_get = Whole._taichi_getattribute
    for name in ("n", "a", "table", "part", "SCALE", "size"):
        assert getattr(w, name) is taichi_get(w, name), name
    assert w.total.__func__ is taichi_get(w, "total").__func__
    # kernels: bound by Taichi's function (its own wrapper type), and they run
    assert type(w.fill) is type(taichi_get(w, "fill"))
    w.part.fill(3.0)
    w.copy_in()
    np.testing.assert_array_equal(w.a.to_numpy(), 3.0 * 2.0 * np.arange(8) + 1.0)
    w.fill(0.5)
    assert w.total() == 0.5 * 2.0 * sum(range(8))


def test_the_engines_parts_all_read_fast():
    """Every data-oriented class of the engine's MRO has the fast read (a class left with
    Taichi's own function would send each read through the chain again)."""
    oriented = [c for c in Engine.__mro__ if getattr(c, "_data_oriented", False)]
    assert len(oriented) >= 5
    for c in oriented:
        assert "_taichi_getattribute" in c.__dict__, c.__name__
