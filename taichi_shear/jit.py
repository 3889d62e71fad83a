"""What a new engine costs before its first step: one saving, and a clock that measures it.

Kernels of a ``@ti.data_oriented`` class are compiled per instance (Taichi keys its compiled
kernels on a weak reference to the object), so every :class:`~taichi_shear.simulation.Simulation`
pays Taichi's Python front end again: the kernels' source is read and parsed and every AST node
is transformed.  The LLVM code is reused from Taichi's offline cache when the configuration was
seen before.  Part of that front end is Taichi 1.7 formatting, for every node of every kernel,
the source excerpt with caret marks that a compile error would print
(``ASTTransformerContext.get_pos_info``, a ``TextWrapper`` per node), error or not: measured
here (docs/benchmarks.md), keeping those texts cut the set-up of 18 simulations
from 35.3 s to 29.9 s (warm offline cache).

:func:`share_source_positions` keeps one copy of each such text per place in the source: the
text depends only on the node's place (file, function, line and columns), so every later
instance gets the very string Taichi would have made, and with it the same IR, the same offline
cache keys and the same error messages.  The source lines of each function are kept likewise
(``inspect.getsourcelines`` scans the file each time).  Nothing else in Taichi is touched; on a
Taichi whose internals differ the saving is skipped and everything works as before.

:class:`CompileClock` (:data:`CLOCK`, installed by :func:`install_clock`) adds up the seconds
Taichi spends making kernels ready, so that a run reports its compile apart from its stepping
and tells a compile from a read of the offline cache.
"""

from __future__ import annotations

import os
import sys
import time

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


# ------------------------------------------------------------------ the compile clock
class CompileClock:
    """Seconds this process has spent making Taichi kernels ready, and how many kernels were
    read from Taichi's offline cache rather than compiled.

    A kernel is made ready in two stages: Taichi's Python front end (``Kernel.materialize``:
    the AST is transformed into Taichi's IR, for every new kernel instance, cache or not) and,
    at its first launch, the back end (``prog.compile_kernel``: LLVM's code generation, or a
    read of the offline cache where the same IR was compiled before).  The clock wraps both:
    the front end's seconds, and the seconds of each compiled kernel's first launch (its code
    generation or cache read, plus that one launch: the stepping kernel's is a launch of no
    steps, a measurement kernel's a few microseconds).  Whether a first launch read the cache
    is Taichi's own word: during it Taichi's log is at its debug level, into a temporary file,
    where its compilation manager writes "Create kernel ... from cache" for a read and "Cache
    kernel ..." for a compile; any other line goes on to stderr.
    """

    def __init__(self):
        self.seconds = 0.0
        self.compiled = 0     # kernels whose code LLVM generated in this process
        self.from_cache = 0   # kernels whose code came from the offline cache
        self._launched: dict = {}  # id(compiled kernel) -> the kernel (kept: ids stay unique)
        self._depth = 0

    def reading(self) -> tuple[float, int, int]:
        """(seconds, compiled, from_cache) so far: take two readings for an interval's."""
        return self.seconds, self.compiled, self.from_cache


CLOCK = CompileClock()
"""This process's compile clock (installed by :func:`install_clock`)."""

FROM_CACHE = "from cache (key="
"""What Taichi 1.7's compilation manager logs (debug level) when it reads a kernel's code from
the offline cache."""

_LEVELS = ("trace", "debug", "info", "warn", "error", "critical")
_clock_installed = False


def _first_launch(call):
    """call() with Taichi's log at its debug level going into a temporary file; returns
    (call's result, whether the kernel's code came from the offline cache).  Lines of that
    log below Taichi's level before the call are dropped, the others go on to stderr.  Where
    stderr or the temporary file cannot be had, call() runs unwatched (counted as compiled)."""
    import tempfile

    from taichi import _logging

    level = next((lv for lv in _LEVELS if _logging.is_logging_effective(lv)), "warn")
    try:
        sys.stderr.flush()
        log = tempfile.TemporaryFile()
    except (OSError, ValueError):  # no stderr, or no room for the log: run it unwatched
        return call(), False
    with log:
        try:
            saved = os.dup(2)
        except OSError:
            return call(), False
        os.dup2(log.fileno(), 2)
        _logging.set_logging_level("debug")
        try:
            result = call()
        finally:  # stderr back, and what Taichi said at the user's level passed on, even on
            _logging.set_logging_level(level)  # an error
            os.dup2(saved, 2)
            os.close(saved)
            log.seek(0)
            text = log.read().decode(errors="replace")
            _pass_on(text, level)
    return result, FROM_CACHE in text


def _pass_on(text: str, level: str) -> None:
    """Write the lines of a captured Taichi log at ``level`` or above (and any line that is
    not a log line) to stderr."""
    keep = {lv[0] for lv in _LEVELS[_LEVELS.index(level):]}
    for line in text.splitlines():
        if not line.startswith("[") or line[1:2].lower() in keep:
            sys.stderr.write(line + "\n")


def install_clock() -> bool:
    """Wrap Taichi's front end and each compiled kernel's first launch with :data:`CLOCK`
    (once per process).  Returns whether it is in place (False: this Taichi's internals are not
    the expected ones; nothing was changed, and the clock stays at zero)."""
    global _clock_installed
    if _clock_installed:
        return True
    try:
        from taichi import _logging
        from taichi.lang.kernel_impl import Kernel

        original_materialize = Kernel.materialize
        original_launch = Kernel.launch_kernel
        _logging.is_logging_effective("debug")
    except (ImportError, AttributeError):
        return False

    def materialize(kernel, *args, **kwargs):
        if CLOCK._depth:
            return original_materialize(kernel, *args, **kwargs)
        CLOCK._depth += 1
        t0 = time.perf_counter()
        try:
            return original_materialize(kernel, *args, **kwargs)
        finally:
            CLOCK.seconds += time.perf_counter() - t0
            CLOCK._depth -= 1

    def launch_kernel(kernel, t_kernel, *args):
        if id(t_kernel) in CLOCK._launched or CLOCK._depth:
            return original_launch(kernel, t_kernel, *args)
        CLOCK._launched[id(t_kernel)] = t_kernel
        CLOCK._depth += 1
        t0 = time.perf_counter()
        cached = False
        try:
            result, cached = _first_launch(lambda: original_launch(kernel, t_kernel, *args))
            return result
        finally:
            CLOCK.seconds += time.perf_counter() - t0
            CLOCK._depth -= 1
            if cached:
                CLOCK.from_cache += 1
            else:
                CLOCK.compiled += 1

    materialize.original = original_materialize
    launch_kernel.original = original_launch
    Kernel.materialize = materialize
    Kernel.launch_kernel = launch_kernel
    _clock_installed = True
    return True
