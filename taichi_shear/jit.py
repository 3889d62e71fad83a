"""What a new engine costs before its first step, and the one saving made here.

Kernels of a ``@ti.data_oriented`` class are compiled per instance (Taichi keys its compiled
kernels on a weak reference to the object), so every :class:`~taichi_shear.simulation.Simulation`
pays Taichi's Python front end again: the kernels' source is read and parsed and every AST node
is transformed.  The LLVM code is reused from Taichi's offline cache when the configuration was
seen before.  Part of that front end is Taichi 1.7 formatting, for every node of every kernel,
the source excerpt with caret marks that a compile error would print
(``ASTTransformerContext.get_pos_info``, a ``TextWrapper`` per node), error or not: measured
here (docs/benchmarks.md, session 10), keeping those texts cut the set-up of 18 simulations
from 35.3 s to 29.9 s (warm offline cache).

:func:`share_source_positions` keeps one copy of each such text per place in the source: the
text depends only on the node's place (file, function, line and columns), so every later
instance gets the very string Taichi would have made, and with it the same IR, the same offline
cache keys and the same error messages.  The source lines of each function are kept likewise
(``inspect.getsourcelines`` scans the file each time).  Nothing else in Taichi is touched; on a
Taichi whose internals differ the saving is skipped and everything works as before.
"""

from __future__ import annotations

_done = False


def share_source_positions() -> bool:
    """Install the per-place copies of Taichi's node texts and source lines (once per process).
    Returns whether they are in place (False: this Taichi's internals are not the expected ones;
    nothing was changed)."""
    global _done
    if _done:
        return True
    try:
        from taichi.lang import kernel_impl
        from taichi.lang.ast import ast_transformer_utils as utils

        context = utils.ASTTransformerContext
        original_pos = context.get_pos_info
        original_lines = kernel_impl.getsourcelines
    except (ImportError, AttributeError):
        return False
    positions: dict = {}
    lines: dict = {}

    def get_pos_info(ctx, node):
        key = (ctx.file, ctx.func.func.__qualname__, ctx.lineno_offset, ctx.indent,
               type(node).__name__, node.lineno, node.end_lineno, node.col_offset,
               node.end_col_offset)
        text = positions.get(key)
        if text is None:
            text = positions[key] = original_pos(ctx, node)
        return text

    def getsourcelines(obj):
        try:
            src, start = lines[obj]
        except KeyError:
            src, start = lines[obj] = original_lines(obj)
        except TypeError:  # not hashable: not kept
            return original_lines(obj)
        return list(src), start

    get_pos_info.original = original_pos
    getsourcelines.original = original_lines
    context.get_pos_info = get_pos_info
    kernel_impl.getsourcelines = getsourcelines
    _done = True
    return True
