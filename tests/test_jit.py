"""The shared copies of Taichi's per-node source texts (taichi_shear/jit.py) change nothing but
the time: every text is the one Taichi makes, and a compile error still points at its line."""

import pytest
import taichi as ti

from taichi_shear import backend, jit


@ti.data_oriented
class _Scaled:
    def __init__(self, n):
        self.a = ti.field(ti.f64, n)

    @ti.kernel
    def fill_scaled(self, c: ti.f64):
        for i in range(self.a.shape[0]):
            if i % 2 == 0:
                self.a[i] = c * i
            else:
                self.a[i] = -c


def test_every_shared_text_is_taichis_own(monkeypatch):
    backend.init("cpu", "f64")
    assert jit.share_source_positions()
    from taichi.lang.ast.ast_transformer_utils import ASTTransformerContext as Context

    shared = Context.get_pos_info
    texts = []

    def checked(ctx, node):
        text = shared(ctx, node)
        assert text == shared.original(ctx, node)
        texts.append(text)
        return text

    monkeypatch.setattr(Context, "get_pos_info", checked)
    for n in (4, 5):  # the second instance is compiled again, from the shared copies
        s = _Scaled(n)
        s.fill_scaled(2.0)
        assert s.a.to_numpy().tolist() == [2.0 * i if i % 2 == 0 else -2.0 for i in range(n)]
    # each compile formats the same places (one text per statement and expression)
    assert len(texts) % 2 == 0 and texts[: len(texts) // 2] == texts[len(texts) // 2:]
    ours = [t for t in texts if __file__ in t]  # (the rest: Taichi's own functions)
    assert len(ours) > 10 and all("^" in t for t in ours)


@ti.data_oriented
class _Broken:
    def __init__(self):
        self.a = ti.field(ti.f64, 3)

    @ti.kernel
    def bad(self):
        for i in range(3):
            self.a[i] = undefined_name  # noqa: F821


def test_a_compile_error_still_names_its_line():
    backend.init("cpu", "f64")
    jit.share_source_positions()
    for _ in range(2):  # the first compile fills the copies, the second reads them
        with pytest.raises(Exception) as info:
            _Broken().bad()
        text = str(info.value)
        assert "undefined_name" in text and __file__ in text and "^" in text


CLOCK_SCRIPT = r"""
import json, sys
import taichi as ti
from taichi_shear import backend, jit
backend.init("cpu", "f64")
backend.optimise_kernels(sys.argv[1] == "full")
a = ti.field(ti.f64, 8)

@ti.kernel
def fill(c: ti.f64):
    for i in a:
        a[i] = c * i

fill(2.0)
fill(3.0)  # a second launch is not a compile
from taichi.lang import impl
total = float(a.to_numpy().sum())  # Taichi's own copy kernel: a second kernel
print(json.dumps({"compiled": jit.CLOCK.compiled, "from_cache": jit.CLOCK.from_cache,
                  "seconds": jit.CLOCK.seconds, "sum": total,
                  "optimised": impl.current_cfg().advanced_optimization}))
"""


def test_the_compile_clock_tells_a_compile_from_a_cache_read(tmp_path):
    """A kernel's first launch in a fresh offline cache is a compile; in the next process the
    same kernel is read from the cache; a build with the optimisations on is cached apart
    (backend.optimise_kernels).  Taichi's own log says which (jit.CompileClock)."""
    import json
    import os
    import subprocess
    import sys

    script = tmp_path / "clock.py"  # a file: Taichi reads a kernel's source
    script.write_text(CLOCK_SCRIPT)
    env = {k: v for k, v in os.environ.items() if k != "TI_ADVANCED_OPTIMIZATION"}
    env["TI_OFFLINE_CACHE_FILE_PATH"] = str(tmp_path / "cache")

    def run(build):
        r = subprocess.run([sys.executable, str(script), build], cwd=tmp_path, env=env,
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr[-2000:]
        assert "from cache" not in r.stderr  # Taichi's debug lines stay in the clock's file
        return json.loads(r.stdout.strip().splitlines()[-1])

    first, second, full = run("quick"), run("quick"), run("full")
    assert first["sum"] == second["sum"] == full["sum"] == 3.0 * sum(range(8))
    assert first["compiled"] >= 2 and first["from_cache"] == 0, first  # fill and to_numpy's
    assert second["compiled"] == 0 and second["from_cache"] == first["compiled"], second
    assert full["compiled"] >= 1 and full["optimised"] and not first["optimised"], full
    assert first["seconds"] > 0
