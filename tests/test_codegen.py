"""What the engine's kernels compile to on x86-64, where it decides whether a trajectory is the
same on every CPU: no fused multiply-add (an FMA rounds once where a multiply and an add round
twice, so a compiler that contracts them gives other last bits on a CPU with FMA than on one
without) and no call into a mathematical library (whose code the C library picks by CPU).  The
kernels then use IEEE-754 additions, multiplications, divisions and square roots alone, which
give the same bits on every x86-64 CPU, whatever instructions (SSE, AVX, AVX-512) carry them.

The assembly is read from Taichi's own dump (``print_kernel_asm``, offline cache off) in a
process of its own.  The control: a multiply-add and an exp compiled with Taichi's fast_math,
which lets LLVM contract the multiply-add, must show an FMA instruction on a CPU with FMA and a
call of exp, or the checks could not fail.
"""

import platform

import pytest
from conftest import run_asm_script

pytestmark = pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64"),
                                reason="reads x86-64 assembly")

SCRIPT = r"""
import glob, json, os, re
import taichi as ti

FMA = re.compile(r"^\s*v?f(n?)m(add|sub)\w*\s", re.M)
LIBM = re.compile(r"\b(exp|log|pow|sin|cos|tan|atan2?|cbrt|expm1|log1p|sqrt)f?(@PLT)?\b")


def scan(folder):
    fma = calls = files = 0
    for f in glob.glob(os.path.join(folder, "*.s")):
        files += 1
        text = open(f).read()
        fma += len(FMA.findall(text))
        calls += sum(1 for line in text.splitlines()
                     if re.match(r"^\s*(call|jmp)\w*\s", line) and LIBM.search(line))
    return {"files": files, "fma": fma, "libm_calls": calls}


from taichi_shear.params import Params
from taichi_shear.simulation import Simulation

out = {}
os.makedirs("engine"); os.chdir("engine")
for name, scene, run in [
        ("free_flight", {"n": 412, "lx": 10.0, "lz": 6.0, "h": 8.0, "seed": 5}, {}),
        ("step_by_step", {"n": 412, "lx": 10.0, "lz": 6.0, "h": 8.0, "seed": 5},
         {"free_flight": False}),
        ("sliding_box", {"kind": "simple_shear", "n": 300, "phi": 0.3, "shear_rate": 0.5},
         {})]:
    p = Params.from_dict({"scene": scene, "contact": {"e": 0.7},
                         "run": {"progress": False, **run}}).validate()
    Simulation(p).run(200)
os.chdir("..")
out["engine"] = scan("engine")

os.makedirs("control"); os.chdir("control")
ti.init(arch=ti.cpu, default_fp=ti.f64, fast_math=True)
a, b, c = (ti.field(ti.f64, 64) for _ in range(3))

@ti.kernel
def multiply_add(s: ti.f64):
    for i in a:
        a[i] = b[i] * c[i] + ti.exp(s * b[i])

multiply_add(1.0)
os.chdir("..")
out["control"] = scan("control")
print(json.dumps(out))
"""


def _cpu_has_fma() -> bool:
    try:
        with open("/proc/cpuinfo") as fh:
            return any(line.startswith("flags") and " fma" in line for line in fh)
    except OSError:
        return False


def test_the_kernels_hold_no_fused_multiply_add_and_call_no_maths_library(tmp_path):
    found = run_asm_script(tmp_path, SCRIPT)
    assert found["engine"]["files"] >= 10, found  # the schedules' kernels were dumped
    assert found["engine"]["fma"] == 0, found
    assert found["engine"]["libm_calls"] == 0, found
    if _cpu_has_fma():
        assert found["control"]["fma"] >= 1, found  # the scan finds a contracted FMA
    assert found["control"]["libm_calls"] >= 1, found  # and a call of exp
