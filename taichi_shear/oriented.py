"""``data_oriented``: Taichi's ``@ti.data_oriented`` with fast host-side attribute reads.

Why: ``ti.data_oriented`` (Taichi 1.7) replaces the class's ``__getattribute__`` by a Python
function that, for every attribute read, looks the name up, reads it through ``super()`` and
asks the value whether it is a kernel (``hasattr(value, "_is_wrapped_kernel")``).  An engine
made of parts (:class:`taichi_shear.engine.Engine` has eight data-oriented classes in its MRO)
runs that function once per class for each read, and the ``hasattr`` on a data-oriented value
(the neighbour list, the engine) runs the whole chain again and ends in an AttributeError.
Measured here (docs/benchmarks.md): ``engine.order`` 5.3 us, ``sampler.eng``
8.6 us, ~340 of these calls per kernel launch of ``Simulation.run``, about 0.3 ms a launch of
1000 steps, a tenth of the paper's cell's stepping time with the free flight.

What changes: a read of a name in the instance's own ``__dict__`` (fields, arrays, numbers,
the parts an object holds) returns it at once; any other name is looked up the way Python
looks it up (methods, properties, class constants), and a kernel among them goes through
Taichi's function, so kernels are bound exactly as Taichi binds them.  The one rule this adds:
an instance attribute never holds a kernel to be bound, and no property is a kernel (none of
this package's classes has either).  Nothing in Taichi is modified; kernels compile
from the same objects, and Taichi's own function is kept on the class as
``_taichi_getattribute``.
"""

from __future__ import annotations

import taichi as ti

_object_getattribute = object.__getattribute__


def data_oriented(cls):
    """``ti.data_oriented(cls)``, then instance attributes read without Taichi's per-read
    lookup (module doc).  Use it in place of ``@ti.data_oriented`` on every class of the
    package that has kernels."""
    cls = ti.data_oriented(cls)
    taichi_getattribute = cls.__getattribute__

    def __getattribute__(self, item):
        own = _object_getattribute(self, "__dict__")
        if item in own:
            return own[item]
        value = _object_getattribute(self, item)  # Python's own lookup: methods, properties
        if hasattr(value, "_is_wrapped_kernel"):   # a kernel: bound the way Taichi binds it
            return taichi_getattribute(self, item)
        return value

    cls._taichi_getattribute = taichi_getattribute
    cls.__getattribute__ = __getattribute__
    return cls
