"""WCSPH stays what it is, on any CPU: three coarse scenes that together exercise the
step (fluid and walls: dam_break; an elastic slab on two fixed rigid posts, a rigid
ball and box falling: rigid_elastic; heat, melting and softening of rigid and elastic
wax on a heated ground: fig09_melt_merge) are run and robust per-frame quantities
(centres of mass, mean velocities, kinetic energies, liquid front and top, mean density
and temperature, strain, rigid rotation, particles per phase, bodies: the list is in
tests/wcsph_reference.py) compared with tests/golden/wcsph/<case>.json within an
absolute tolerance per kind of quantity, wide enough for round-off, narrow enough for a
change of the physics. After an intended change, rewrite the references with
``python tests/wcsph_reference.py`` and say why in the commit.

Measured with ``python tests/wcsph_reference.py diff ...`` on the references' commit
(AMD znver1, 2 cores). Round-off, against references made with one thread and a warm
cache: NUMBA_NUM_THREADS=2 (the same frames bit for bit); an empty Numba cache, on 1 and
on 2 threads (code compiled cold and code loaded from the cache differ in the last bits:
at most 1.1e-7 of a tolerance); the particles numbered in 3 random orders, which
reorders every sum (at most 2.9e-7 of a tolerance); initial positions times
1 + 1e-12 U(-1, 1), 5 seeds (at most 9.0e-4 of a tolerance: the largest spread, the one
in the table). The nudge's spread grows linearly with it (x100 per x100 up to 1e-6,
without a phase count or the step count moving), so at these durations the cases are
far from chaos. Real changes: dam_break gas_constant +1% and +5%, artificial_viscosity
+5% and x2, gravity -0.5% and -2%; rigid_elastic youngs_modulus x0.95 and x0.8,
gas_constant +5%, stone viscosity x2, rubber damping x2, gravity -0.5% and -2%; fig09
diffusivity x1.05 and x1.2, gas_constant +1% and +5%, viscosity x2, youngs_modulus x0.8,
gravity -2%, melting point +1 K. Largest |diff| over frames and quantities of a kind:

    quantity (unit)        round-off  tolerance  smallest real changes: |diff|
    centre of mass (m)     2.0e-12    1e-8       dam k+1%: 8.9e-6; damping x2: 6.3e-6
    front, top (m)         4.1e-11    1e-7       dam k+1%: 2.3e-5
    mean velocity (m/s)    2.1e-10    1e-6       dam k+1%: 2.1e-4; damping x2: 3.5e-4
    kinetic energy (J)     6.7e-11    1e-7       damping x2: 9.3e-5; dam k+1%: 2.4e-4
    mean density (kg/m^3)  2.5e-8     1e-4       damping x2: 0.014; dam k+1%: 0.14
    mean temperature (K)   1.4e-9     1e-5       fig09 k+1%: 0.23 (only fig09 heats)
    mean strain (-)        4.5e-12    1e-8       damping x2: 5.1e-6
    rigid angle (rad)      9.0e-12    1e-8       fig09 k+1%: 1.9e-3
    rigid |omega| (rad/s)  2.3e-9     1e-5       fig09 k+1%: 0.23
    particles per phase    0          0          fig09 k+1%: 3
    bodies (count)         0          0          (no change tried split or joined one)

("damping x2": rigid_elastic's rubber damping, seen by the slab.)

So each tolerance is 1,100-7,100 times the largest round-off spread and at least 140
times under what the smallest real change tried moved the quantity; every change tried
moves quantities of several kinds beyond their tolerance (test_a_real_change_is_caught
checks one). Not every quantity sees every change: the falling ball and box of
rigid_elastic feel only gravity (they would reach the slab after the case's 0.1 s), and
fig09 melts and softens but neither refreezes nor joins before 0.3 s (its cooling starts
at 0.4 s; liquid count never falls, bodies stay 3).
"""

import json
import re

import pytest

from wcsph_reference import CASES, GOLDEN, compare, run


def _reference(name):
    return json.loads((GOLDEN / f"{name}.json").read_text())


def _report(bad, limit=25):
    lines = [m for _, m in bad[:limit]]
    if len(bad) > limit:
        lines.append(f"... and {len(bad) - limit} more")
    return "\n".join(lines)


@pytest.mark.parametrize("name", [c[0] for c in CASES])
def test_wcsph_quantities_within_tolerance(name):
    bad = compare(name, run(name), _reference(name))
    assert not bad, (f"{name}: {len(bad)} quantities out of tolerance (after an "
                     "intended change: python tests/wcsph_reference.py)\n"
                     + _report(bad))


def test_a_real_change_is_caught():
    # the shortest case with its gas constant 5% up: every kind of quantity the case has
    # must see it (measured: 4 particles changed phase, centres of mass moved 1e-3 m)
    name = "fig09_melt_merge"
    bad = compare(name, run(name, ["materials.rigid_wax.gas_constant=210",
                                   "materials.elastic_wax.gas_constant=210"]),
                  _reference(name))
    kinds = {re.sub(r"_[xyz]$", "", q.rsplit("/", 1)[-1]) for q, _ in bad}
    assert {"com", "vel", "front", "top", "kinetic_energy", "mean_density",
            "mean_temperature", "mean_strain", "angle", "omega", "liquid", "elastic",
            "rigid"} <= kinds, (sorted(kinds), _report(bad))
