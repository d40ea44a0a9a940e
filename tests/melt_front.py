"""Where a melting block melted: the tests of the retuned paper scenes (Figs. 1, 9, 10)
assert that the blocks melt at the foot and keep most of their height (issue 15)."""

import numpy as np


class MeltFront:
    """An ``on_step`` callback of Solver.advance_to that records, per particle, the height
    at which it first became liquid; ``front`` and ``top`` give, for one scene object, the
    highest of those heights and the object's present top (98th percentile of its
    particles' heights), both in units of the object's initial top (its highest particle
    centre: the blocks stand on the floor at z = 0)."""

    def __init__(self, solver):
        st = solver.state
        self.oid = st.in_output_order("object_id")
        z = st.in_output_order("x")[:, 2]
        self.height = {int(k): float(z[self.oid == k].max()) for k in np.unique(self.oid)}
        self.melt_z = np.full(st.n, np.nan)
        self.solver = solver

    def __call__(self, solver):
        st = solver.state
        new = (st.phase == 0) & np.isnan(self.melt_z[st.pid])
        if new.any():
            self.melt_z[st.pid[new]] = st.x[2, new]

    def front(self, oid):
        z = self.melt_z[(self.oid == oid) & np.isfinite(self.melt_z)]
        return float(z.max()) / self.height[oid] if z.size else 0.0

    def top(self, oid):
        z = self.solver.state.in_output_order("x")[:, 2][self.oid == oid]
        return float(np.percentile(z, 98)) / self.height[oid]

    def melted(self, oid):
        return float(np.mean(np.isfinite(self.melt_z[self.oid == oid])))
