"""LAMMPS as the peer code: taichi-shear's contact law in LAMMPS's conventions, and a timed run of
any shear-cell state (``taichi-shear bench --scaling`` times LAMMPS beside us at every N).

LAMMPS is optional: nothing here runs without ``lmp`` on the PATH (:func:`have_lammps`).  The
conversion (:func:`lammps_variables`) is shared with examples/lammps_crosscheck, which runs the
same cells with dumps and wall-force sums; :data:`BENCH_DECK` is the lean deck for timing only
(``fix nve`` on the flowing spheres, no torques: they are frictionless; no flat planes: at
psi = pi/5 the bumpy walls keep every sphere away from them; no output during the run).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess

BENCH_DECK = """\
# taichi-shear bench --scaling: the shear cell of a taichi-shear state, timed in LAMMPS.
# Variables (set with -var by taichi_shear.lammps_peer): data, kn, gnl, wallrho, dt, skin,
# vtop, nequil (untimed steps), nrun (timed steps).
units           lj
atom_style      sphere
dimension       3
boundary        p f p
newton          off
comm_modify     vel yes
processors      * 1 *
read_data       ${data}
group           flow type 1
group           top type 3
group           wall type 2 3
set             group wall density ${wallrho}
pair_style      gran/hooke ${kn} 0.0 ${gnl} 0.0 0.0 0
pair_coeff      * *
neighbor        ${skin} bin
neigh_modify    delay 0 every 1 check yes exclude type 2 2 exclude type 3 3 exclude type 2 3
timestep        ${dt}
fix             integ flow nve
fix             mvtop top move linear ${vtop} 0.0 0.0
thermo          1000000
run             ${nequil}
run             ${nrun}
"""

LOOP_LINE = re.compile(r"Loop time of ([\d.eE+-]+) on (\d+) procs for (\d+) steps")


def have_lammps() -> bool:
    """True where LAMMPS (``lmp``) is on the PATH."""
    return shutil.which("lmp") is not None


def lammps_variables(params, sim_contact: dict, scene, dt: float, steps: int, every: int,
                     skin: float = 0.1) -> dict:
    """The decks' -var values for a run of ``params`` (taichi_shear Params): taichi-shear's
    contact law in LAMMPS's conventions.  A wall contact's damping in LAMMPS is m_eff gnl v_n
    with m_eff = m m_w / (m + m_w); the wall density is chosen so that this equals gamma_n of
    wall contacts (possible while it is below 2 gamma_n of pairs).  ``every``: output interval
    (steps) of the cross-check's deck; ``ylo``/``yhi``: its flat planes (far away if the scene
    has none)."""
    from .units import SPHERE_MASS, SPHERE_VOLUME

    m = SPHERE_MASS
    g_pp, g_w = sim_contact["gamma_n"], sim_contact["gamma_n_wall"]
    gnl = g_pp / (m / 2.0)
    m_eff_wall = g_w / gnl
    if not 0.0 < m_eff_wall < m:
        raise ValueError(f"gamma_n of wall contacts ({g_w:.6g}) must lie below 2 gamma_n of pairs "
                         f"({2 * g_pp:.6g}) for LAMMPS's single gamma_n")
    m_wall = m * m_eff_wall / (m - m_eff_wall)
    planes = scene.flat_wall_planes
    return {"kn": params.contact.kn, "gnl": gnl, "wallrho": m_wall / SPHERE_VOLUME,
            "gnw": g_w / m, "dt": dt, "skin": skin, "nrun": steps,
            "vtop": scene.wall_speed, "every": every,
            "ylo": planes[0].y if planes else -1e6, "yhi": planes[1].y if planes else 1e6}


def deck_command(deck: str, variables: dict, ranks: int, log: str = "none",
                 quiet: bool = False) -> list[str]:
    """The command line that runs ``deck`` with ``variables`` on ``ranks`` MPI ranks (LAMMPS's
    log to ``log``; ``quiet``: nothing on the screen)."""
    cmd = ["lmp", "-in", deck, "-log", log] + (["-screen", "none"] if quiet else [])
    for k, val in variables.items():
        cmd += ["-var", k, format(float(val), ".17g") if isinstance(val, float) else str(val)]
    if ranks > 1:
        cmd = ["mpirun", "--allow-run-as-root", "--oversubscribe", "-np", str(ranks)] + cmd
    return cmd


def write_bench_files(sim, folder: str, skin: float) -> dict:
    """The data file of ``sim``'s current state and the bench deck in ``folder``; returns the
    deck's variables (without nequil/nrun) with ``data`` and ``deck`` (paths)."""
    from .export import write_lammps_data

    os.makedirs(folder, exist_ok=True)
    data = os.path.join(folder, "start.data")
    write_lammps_data(data, sim.state_arrays(sim.snapshot()), sim.meta())
    deck = os.path.join(folder, "in.bench")
    with open(deck, "w") as fh:
        fh.write(BENCH_DECK)
    v = lammps_variables(sim.params, sim.contact, sim.scene, sim.dt, 0, 1, skin)
    keep = ("kn", "gnl", "wallrho", "dt", "skin", "vtop")
    out = {k: v[k] for k in keep}
    out.update(data=data, deck=deck)
    return out


def run_bench_deck(files: dict, nequil: int, nrun: int, ranks: int,
                   timeout: float = 3600) -> subprocess.CompletedProcess:
    """Run the bench deck of :func:`write_bench_files`'s files (``nequil`` untimed, then ``nrun``
    timed steps) on ``ranks`` MPI ranks; LAMMPS's screen output in ``stdout``."""
    variables = {k: v for k, v in files.items() if k != "deck"}
    variables.update(nequil=nequil, nrun=nrun)
    return subprocess.run(deck_command(files["deck"], variables, ranks), capture_output=True,
                          text=True, timeout=timeout, cwd=os.path.dirname(files["deck"]))


def time_lammps(files: dict, nequil: int, nrun: int, ranks: int, timeout: float = 3600) -> float:
    """LAMMPS's steps/s over ``nrun`` timed steps after ``nequil`` untimed ones, from the files
    of :func:`write_bench_files` (its "Loop time" of the timed run); NaN if the run failed."""
    r = run_bench_deck(files, nequil, nrun, ranks, timeout)
    loops = LOOP_LINE.findall(r.stdout)
    if r.returncode != 0 or not loops:
        return float("nan")
    seconds, _, steps = loops[-1]
    return int(steps) / float(seconds)
