"""Phase change: Solenthaler et al. 2007 §Phase Changes (Fig. 5) and "Phase Changes of
Elastic and Rigid Bodies".

Each particle's phase follows its temperature and its material's t_solid <= t_melt:
liquid above t_melt, the material's solid kind (elastic or rigid) below t_solid, and in
between elastic with E = E_max (t_melt - T) / (t_melt - t_solid) (``stiff``, Poisson's
ratio fixed). Equal points skip the elastic stage. The bond table follows in one place,
after every heat pass (temperatures change nowhere else), touching only the particles
that changed:

- melting (solid -> liquid): every bond of the particle is removed, both directions;
- solidification (liquid -> solid): the particle is bonded to every solid particle within
  h, whatever object it came from, with x_ij from the current positions. Bonding across
  objects is what merges bodies; touching bodies that never melt stay distinct, since
  bonds are made only here and at the start.

Then (Solver.change_phase) the gradients of the particles whose bonds changed are
recomputed, bodies are recounted (connected components), and rigid bodies are rebuilt
from their particles' positions and velocities, which conserves linear and angular
momentum through merges and splits (sim/solids/rigid.py).

Pressure inside a body: the paper applies the SPH pressure between all particles. For
bodies that never melt we leave it out by default (the body's stiffness is then E, as
measured in tests/test_elastic*.py); materials with a melting point keep it (the
material's ``body_pressure``, default 1 for them): a body refrozen from a disordered
liquid without it sagged and shook under its own weight (particle speeds of 1-4 m/s in a
resting 8 cm block, measured; with it 0.01 m/s), because the SPH strain of a disordered
bond set has zero-energy modes that only the pressure's volumetric stiffness resists
(hourglass control after Ganzenmüller 2015 was tried and did not help). In any case an
almost molten particle (E near 0) feels the pressure of its body in the share
1 - min(shield_i, shield_j), shield = stiff (1 - body_pressure).
"""

import numpy as np
from numba import njit, prange

from ...phases import BOUNDARY, ELASTIC, LIQUID, RIGID, SOLID
from ..solids.bonds import COINCIDENT, add_bonds, partners, remove_bonds_of
from ..effect import Effect
from ..registry import SCRATCH, SOLVER


@njit(cache=True, parallel=True)
def classify(temperature, material, t_melt, t_solid, solid_kind, body_pressure, phase, stiff,
             shield):
    """Phase and stiffness of every particle from its temperature (in place).

    temperature : (N,) K; material : (N,) int32; t_melt, t_solid : (M,) K (+inf: never
    melts); solid_kind : (M,) int8, the phase below t_solid (0 for a material that is
    always liquid); body_pressure : (M,) share of pressure inside a body. phase : (N,) int8
    (BOUNDARY, retired splashes, is left alone); stiff : (N,) share of E_max in [0, 1];
    shield : (N,) stiff (1 - body_pressure). Compare phases to see the changes.
    """
    for i in prange(temperature.shape[0]):
        if phase[i] == BOUNDARY:
            continue
        m = material[i]
        kind = solid_kind[m]
        t = temperature[i]
        if kind == 0 or t >= t_melt[m]:
            phase[i] = LIQUID
            stiff[i] = 0.0
        elif t <= t_solid[m]:
            phase[i] = kind
            stiff[i] = 1.0
        else:
            phase[i] = ELASTIC  # softening towards t_melt
            stiff[i] = (t_melt[m] - t) / (t_melt[m] - t_solid[m])
        shield[i] = stiff[i] * (1.0 - body_pressure[m])


@njit(cache=True)
def solid_pairs(x, phase, pid, off, end, nbr, h, new, pi, pj, dx):
    """Bonds to make for the newly solid particles (solver indices ``new``): every solid
    particle within h (and not coincident: bonds.COINCIDENT), from the step's pair list
    (sim/neighbours/pair_list.py: rows off[i]:end[i] of nbr). Fills pi, pj (pids) and
    dx = x_i - x_j as far as they reach; returns the count of every pair found, which
    may exceed their length (then call again with arrays that long). Both orders of a
    pair of new solids appear; add_bonds skips the second."""
    h2 = h * h
    eps2 = (COINCIDENT * h) ** 2
    k = 0
    for a in range(new.shape[0]):
        i = new[a]
        for e in range(off[i], end[i]):
            j = nbr[e]
            if not (phase[j] == ELASTIC or phase[j] == RIGID):
                continue
            d0 = x[0, i] - x[0, j]
            d1 = x[1, i] - x[1, j]
            d2 = x[2, i] - x[2, j]
            if eps2 < d0 * d0 + d1 * d1 + d2 * d2 < h2:
                if k < pi.shape[0]:
                    pi[k], pj[k] = pid[i], pid[j]
                    dx[0, k], dx[1, k], dx[2, k] = d0, d1, d2
                k += 1
    return k


class PhaseChange(Effect):
    """Phase change of one run: the per-step classification and the bond edits; as an
    effect (sim/effect.py), the update stage after each heat pass."""

    # per-particle arrays (sim/registry.py): the phases before a pass, by solver index
    PARTICLE_ARRAYS = {"old": (SOLVER, SCRATCH)}

    name = "phase_change"

    def __init__(self, model, state, bonds):
        self.model = model
        self.bonds = bonds  # the solids' bond table (bonds.Bonds), edited here
        self.enabled = model.materials.changes_phase
        self.old = state.phase.copy()
        self.melted = 0
        self.frozen = 0
        self.left_out = 0  # bonds that found no free slot (the table's capacity)

    def update(self, ctx):
        """Phases from the temperatures of this step's heat pass; the pids around the
        bond edits (the solids follow), or None."""
        if not ctx.heated:
            return None
        return self.step(ctx.state, self.bonds, ctx.pair_list)

    def step(self, state, bonds, pair_list):
        """Reclassify every particle (phase, stiffness); on any change edit the bond table
        ``bonds`` (bonds.Bonds): a melted particle loses its bonds, a frozen one bonds to
        every solid particle within h. Returns the pids around the edits (those whose
        bonds or phase changed: the solids' masks, the elastic geometry and the bodies
        must follow, Solver.change_phase), or None when no phase changed.
        ``pair_list()`` gives the step's pair list at the current positions (called only
        when a particle freezes)."""
        if not self.enabled:
            return None
        mats = self.model.materials
        np.copyto(self.old, state.phase)
        classify(state.temperature, state.material, mats.t_melt, mats.t_solid,
                 mats.solid_kind, mats.body_pressure, state.phase, state.stiff, state.shield)
        changed = np.flatnonzero(self.old != state.phase)
        if len(changed) == 0:
            return None
        was_solid = np.isin(self.old[changed], SOLID)
        now_solid = np.isin(state.phase[changed], SOLID)
        b = bonds
        edited = [np.zeros(0, dtype=np.int64)]  # pids whose bonds change
        melt = changed[was_solid & ~now_solid]
        if len(melt):
            edited.append(partners(b.offsets, b.nbr, b.active, state.pid[melt]))
            remove_bonds_of(b.offsets, b.rev, b.active, state.pid[melt])
            self.melted += len(melt)
        freeze = changed[~was_solid & now_solid].astype(np.int64)
        if len(freeze):
            cap = 64 * len(freeze)
            nl = pair_list()
            while True:
                pi = np.empty(cap, dtype=np.int64)
                pj = np.empty(cap, dtype=np.int64)
                dx = np.empty((3, cap))
                k = solid_pairs(state.x, state.phase, state.pid, nl.off, nl.end, nl.nbr,
                                self.model.h, freeze, pi, pj, dx)
                if k <= cap:
                    break
                cap = k  # more solid neighbours than guessed (a large smoothing_ratio)
            _, full = add_bonds(b.offsets, b.nbr, b.rev, b.x0, b.active, pi[:k], pj[:k],
                                np.ascontiguousarray(dx[:, :k]))
            self.left_out += full
            self.frozen += len(freeze)
            edited += [state.pid[freeze], pi[:k], pj[:k]]
        # phases that changed without a bond edit (rigid <-> elastic) change masks only
        edited.append(state.pid[changed].astype(np.int64))
        return np.concatenate(edited)
