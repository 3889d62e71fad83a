"""The state of a run at a step boundary as NumPy arrays: one typed :class:`Snapshot`, built in
one place (:meth:`taichi_shear.simulation.Simulation.snapshot`) and read by the measurements,
the writers and the renderer."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Snapshot:
    """x, v: positions (d) and velocities (V) of every sphere (n_all, 3), flowing ones first;
    acc: accelerations of the flowing spheres (n_flow, 3) or None; step, time (d/V);
    wall_sums: the force (2, 3) of the flowing spheres on the bottom and top walls summed over
    every step since the run began (the driver's counter, in rho_p d^4 V^2 / d ... i.e. force x
    steps; divide differences by the steps between two readings), wall_steps: the steps summed;
    pairs: the neighbour list's candidate pairs (i, j) if asked for, else None (a k-d tree
    search finds them then).  None for what a saved file does not hold."""

    x: np.ndarray
    v: np.ndarray
    n_flow: int
    step: int
    time: float
    acc: np.ndarray | None = None
    wall_sums: np.ndarray | None = None
    wall_steps: int | None = None
    pairs: tuple[np.ndarray, np.ndarray] | None = None

    def flowing(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities of the flowing spheres."""
        return self.x[: self.n_flow], self.v[: self.n_flow]

    def arrays(self, scene) -> dict:
        """The arrays of a state file (io.write_state) for this snapshot of ``scene``."""
        return {"x": self.x, "v": self.v, "acc": self.acc, "step": self.step, "time": self.time,
                "n_flow": scene.n_flow, "wall_id": scene.wall_id, "box": np.array(scene.box),
                "y_lo": scene.y_lo}
