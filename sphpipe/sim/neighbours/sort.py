"""The cell sort of a run's state (sphpipe/grid.py bins, this module reorders): every
carried array of the state registry follows the sort, and ``where`` maps each particle id
to its current solver index, refreshed by every sort, for the solids' arrays kept in
particle-id order (sim/solids/)."""

import numpy as np
from numba import njit, prange

from ...grid import SortedGrid, gather, gather_vec
from ..registry import PID, SCRATCH


@njit(cache=True, parallel=True)
def locate(pid, where):
    """where[pid[i]] = i: the solver index of every particle id."""
    for i in prange(pid.shape[0]):
        where[pid[i]] = i


class ParticleSort:
    """The cell sort of a state: ``sort()`` bins the particles into the grid's cells and
    reorders every carried array of the state registry (State.VEC and State.SCALAR) by
    cell, into buffers allocated once; State.DERIVED arrays are recomputed by the force
    pass that always follows. ``count``: sorts so far. ``where`` (N,) int64: the solver
    index of each particle id after the last sort (updated in place: a reference to it stays
    current)."""

    # per-particle arrays (sim/registry.py): pid -> solver index after the last sort
    PARTICLE_ARRAYS = {"where": (PID, SCRATCH)}

    def __init__(self, grid, state):
        self.state = state
        self.sorter = SortedGrid(grid, state.n)
        self.scratch = {name: np.empty_like(getattr(state, name))
                        for name in state.VEC + state.SCALAR}
        self.where = np.arange(state.n, dtype=np.int64)
        self.count = 0

    def __call__(self):
        st, sg = self.state, self.sorter
        sg.sort(st.x)
        order = sg.order
        for name in st.VEC + st.SCALAR:
            src = getattr(st, name)
            dst = self.scratch[name]
            (gather_vec if src.ndim == 2 else gather)(src, order, dst)
            setattr(st, name, dst)
            self.scratch[name] = src
        gather(sg.cells, order, st.cells)
        locate(st.pid, self.where)
        self.count += 1
