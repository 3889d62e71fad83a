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
