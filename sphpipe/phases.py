"""The phase codes of particles, in one place: the solver's state, the frames' ``phase``
dataset (docs/frames.md), the surfaces and the renderer all use these. Scene files
name phases with strings (``phase = "elastic"``), never with these numbers.
"""

from enum import IntEnum


class Phase(IntEnum):
    LIQUID = 0    # SPH fluid, an unknown of the pressure solve
    ELASTIC = 1   # bonded elastic solid (also a solid softening towards its melting point)
    RIGID = 2     # particle of a rigid body
    BOUNDARY = 3  # wall particles, and fluid fixed on the ground outside an open tank
    WAITING = 4   # waiting in an emitter: not yet in the scene (frames only)


# the same codes as plain ints, for Numba kernels (global ints compile to constants)
LIQUID, ELASTIC, RIGID, BOUNDARY, WAITING = (int(p) for p in Phase)
SOLID = (ELASTIC, RIGID)
