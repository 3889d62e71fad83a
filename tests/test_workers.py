"""The suite's own machinery under pytest-xdist (tests/conftest.py): a test marked
`whole_machine` never runs beside another test, while the others share the workers.  (With the
lock turned off, a sleeper marked whole_machine started beside a plain one: the test fails.)"""

import os
import shutil
import subprocess
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))

SLEEPERS = '''
import os, time
import pytest

def note(name, what):
    with open(os.environ["SLEEPERS_LOG"], "a") as f:
        f.write(f"{time.monotonic():.6f} {os.environ['PYTEST_XDIST_WORKER']} {name} {what}\\n")

@pytest.mark.parametrize("k", range(10))
def test_plain(k):
    note(f"plain{k}", "start"); time.sleep(0.2); note(f"plain{k}", "end")

@pytest.mark.whole_machine
@pytest.mark.parametrize("k", range(3))
def test_alone(k):
    note(f"alone{k}", "start"); time.sleep(0.5); note(f"alone{k}", "end")
'''


def test_a_whole_machine_test_runs_alone_on_two_workers(tmp_path):
    pytest.importorskip("xdist", reason="pytest-xdist is not installed (pip install '.[test]')")
    suite = tmp_path / "suite"
    suite.mkdir()
    shutil.copy(os.path.join(HERE, "conftest.py"), suite / "conftest.py")
    (suite / "test_sleepers.py").write_text(SLEEPERS)
    log = tmp_path / "log.txt"
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST_")}  # not our worker's
    env["SLEEPERS_LOG"] = str(log)
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-n", "2", "-p", "no:cacheprovider",
                        "--basetemp", str(tmp_path / "base"), str(suite)], capture_output=True,
                       text=True, env=env, cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    events = sorted((line.split() for line in log.read_text().splitlines()),
                    key=lambda e: float(e[0]))
    assert len(events) == 26 and {e[1] for e in events} == {"gw0", "gw1"}
    running = set()
    for _, _, name, what in events:
        if what == "start":
            assert not (name.startswith("alone") and running), (name, running)
            assert not any(n.startswith("alone") for n in running), (name, running)
            running.add(name)
        else:
            running.discard(name)
