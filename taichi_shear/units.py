"""Units, the sphere's constants and the allowed names of the code's choices: the one place they
are defined (pure Python).  The parameter schema, the backend, the engine and the renderer all
take them from here.

Everything is nondimensional: particle diameter d = 1, particle density rho_p = 1, wall speed
V = 1.  Times are in d/V, velocities in V, stresses in rho_p V^2, stiffness k_n in rho_p d V^2,
damping gamma_n in rho_p d^2 V, temperatures in V^2 (docs: README, "Units").
"""

import math

DIAMETER = 1.0
"""Diameter of every sphere, flowing or wall (d)."""
RADIUS = 0.5 * DIAMETER
"""Radius of a sphere (d)."""
DENSITY = 1.0
"""Particle density (rho_p)."""
SPHERE_VOLUME = math.pi / 6.0 * DIAMETER**3
"""Volume of a sphere (d^3)."""
SPHERE_MASS = DENSITY * SPHERE_VOLUME
"""Mass of a sphere (rho_p d^3)."""
WALL_SPEED = 1.0
"""Speed of the moving wall, the unit of velocity (V)."""

SCENE_KINDS = ("shear", "binary", "box", "simple_shear")
WALL_KINDS = ("hex", "disordered")
INITS = ("rest", "linear")
PLACEMENTS = ("random", "lattice")
DASHPOT_VELOCITIES = ("predicted", "half_step")
PARTNERS = ("sphere", "wall_sphere", "flat_wall")
PRECISIONS = ("f64", "f32")
ARCHES = ("cpu", "gpu", "cuda", "vulkan")
MODES = ("serial", "parallel")
"""Stepping modes of the engine (run.mode adds "auto")."""
VIEWS = ("side", "slab", "oblique", "wall_bottom", "wall_top")
COLORINGS = ("vx", "fluct", "height", "status")
