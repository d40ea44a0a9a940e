"""The frozen model (materials, constants, geometry) and the mutable particle state.

Numba code takes the arrays held here, never these objects. Units are SI throughout.
"""

import dataclasses
import math

import numpy as np

from ..phases import Phase
from ..scene import schema
from ..scene.load import SceneError
from ..scene.sampling import sample_object, shape_bounds, wall_particles
from . import budget
from .fluid.boundary import wall_layers
from .solids.elastic import lame
from .fluid.emitter import EmitterModel, emitter_particles
from .kernels import wendland
from .registry import SCRATCH, SOLVER, STATE, by_pid

# the phase codes (sphpipe/phases.py), under the names tests and scripts import from here
PHASE_LIQUID, PHASE_ELASTIC, PHASE_RIGID, PHASE_BOUNDARY = (Phase.LIQUID, Phase.ELASTIC,
                                                          Phase.RIGID, Phase.BOUNDARY)


def table_keys(material=schema.Material):
    """The keys of ``[materials.NAME]`` that are a table of ``Materials`` as they are:
    every field of the schema's ``Material`` whose value is a plain number or bool
    (integers and floats as float64, bools as bool) and never None, in the schema's
    order; not the renderer's keys (``render_only`` on the field: opacity) and not the
    keys ``Materials`` derives a table of the same name from (viscosity) or has another
    attribute of that name (a property), which would be served instead."""
    derived = {f.name for f in dataclasses.fields(Materials)} | set(vars(Materials))
    out = []
    for name, f in material.model_fields.items():
        extra = f.json_schema_extra if isinstance(f.json_schema_extra, dict) else {}
        if (f.annotation in (bool, int, float) and f.default is not None
                and not extra.get("render_only") and name not in derived):
            out.append(name)
    return tuple(out)


def _dtype(key, material=schema.Material):
    return bool if material.model_fields[key].annotation is bool else np.float64


@dataclasses.dataclass(frozen=True, init=False)
class Materials:
    """Material tables indexed by the per-particle material id, in the order of
    ``names``.

    Every plain number or bool key of the scene's ``[materials.NAME]`` (``table_keys()``:
    rest_density, gas_constant, youngs_modulus, elastic_limit, gradient_correction,
    zero_energy_control, surface_tension, ...) is a table of the same name, an (M,)
    float64 or bool array held in ``tables`` and read as an attribute
    (``materials.gradient_correction``); a new such key is one line in
    sphpipe/scene/schema.py. The fields below are the tables derived from several keys
    or with a conditional default, made by ``build``; where one has the name of a scene
    key (viscosity) the derived table is the one served.

    Any table may be None (not given: tests build partial Materials by hand); the code
    that reads one says what None means. An attribute that is neither a field nor a
    table key raises AttributeError.

    Attributes
    ----------
    names : tuple of str, material names as in the scene.
    viscosity : (M,) float64, Pa s: the material's viscosity plus the numerical
        viscosity rho0 alpha h c / 10 (Monaghan 1992's artificial viscosity written as
        a kinematic viscosity, c = sqrt(k) of the material). Derived: it replaces the
        scene's ``viscosity``.
    elastic ... shear_modulus : (M,) elastic material tables (sim/solids/elastic.py).
    tables : {key: (M,) array} of the scene's plain keys (see above).
    """

    names: tuple
    viscosity: np.ndarray = None
    elastic: np.ndarray = None        # (M,) bool: bonded elastic material (phase)
    lame_lambda: np.ndarray = None    # (M,) Pa, from youngs_modulus and poisson_ratio
    shear_modulus: np.ndarray = None  # (M,) Pa, from youngs_modulus and poisson_ratio
    rigid: np.ndarray = None          # (M,) bool: rigid-body material (phase; sim/solids/rigid.py)
    solid_kind: np.ndarray = None     # (M,) int8: PHASE_ELASTIC/RIGID below t_solid, 0 never
    t_melt: np.ndarray = None         # (M,) K, +inf: never melts
    t_solid: np.ndarray = None        # (M,) K, +inf: always its solid kind (if any)
    body_pressure: np.ndarray = None  # (M,) share of pressure inside one body, 0..1
    tables: dict = None               # {table_keys() entry: (M,) array}

    def __init__(self, names, tables=None, **kw):
        """``Materials(names=..., <field>=..., <table key>=...)``: the derived tables by
        their field names, the scene's plain keys by their key names (or all of them as
        ``tables``); TypeError for any other name."""
        tables = dict(tables or {})
        fields = {f.name for f in dataclasses.fields(self)} - {"names", "tables"}
        for k, v in kw.items():
            if k in fields:
                continue
            if k not in TABLE_KEYS:
                raise TypeError(f"Materials() got an unexpected keyword argument {k!r}")
            tables[k] = v
        unknown = sorted(set(tables) - set(TABLE_KEYS))
        if unknown:
            raise TypeError(f"Materials(): {unknown} are not material table keys")
        object.__setattr__(self, "names", names)
        for k in fields:
            object.__setattr__(self, k, kw.get(k))
        object.__setattr__(self, "tables", tables)

    def __getattr__(self, name):
        # only for names that are not fields: a scene key's table (None if not given)
        if name in TABLE_KEYS:
            return (self.__dict__.get("tables") or {}).get(name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r} "
                             "(neither a derived table nor a [materials] key)")

    def __dir__(self):
        return sorted(set(super().__dir__()) | set(TABLE_KEYS))

    @property
    def changes_phase(self):
        return self.t_melt is not None and bool(np.isfinite(self.t_melt).any())

    @property
    def can_be_elastic(self):
        """(M,) bool: materials whose particles can be elastic, so carry explicit elastic
        waves: elastic ones, and rigid ones that soften between t_solid and t_melt (elastic
        there with E up to youngs_modulus; sim/thermal/phase.py). Missing the second kind let the
        last softening particles of a melting rigid ball run at twice their P-wave step
        bound and shoot out at 1-4 m/s."""
        n = len(self.names)
        out = np.zeros(n, dtype=bool) if self.elastic is None else self.elastic.copy()
        if self.solid_kind is not None and self.t_melt is not None:
            out |= (self.solid_kind > 0) & np.isfinite(self.t_melt) & (self.t_solid < self.t_melt)
        return out

    @property
    def wave_speed(self):
        """Largest elastic P-wave speed sqrt((lambda + 2 G) / rho0) over the materials that
        can be elastic (m/s), 0 for none."""
        elastic = self.can_be_elastic
        if not elastic.any() or self.lame_lambda is None:
            return 0.0
        wave = np.sqrt((self.lame_lambda + 2.0 * self.shear_modulus) / self.rest_density)
        return float(wave[elastic].max())


# the scene keys that are tables of Materials as they are (table_keys())
TABLE_KEYS = table_keys()


@dataclasses.dataclass(frozen=True)
class HeatSourceModel:
    """A heat source box (sim/thermal/heat.py): lo, hi (3,) m; temperature K; intervals
    ((start, end), ...) s or None for always on."""

    lo: np.ndarray
    hi: np.ndarray
    temperature: float
    intervals: tuple = None


@dataclasses.dataclass(frozen=True)
class HeatModel:
    """Heat settings of a run (sim/thermal/heat.py). ``enabled`` is False when no material
    diffuses heat and nothing cools, so the step skips the heat pass."""

    enabled: bool
    diffusivity_max: float
    sources: tuple
    surface_cooling: float
    ambient_temperature: float
    cooling_intervals: tuple = None


@dataclasses.dataclass(frozen=True)
class Model:
    """Everything that does not change during a run.

    Attributes
    ----------
    spacing : float, initial lattice spacing s (m).
    h : float, kernel support radius (m).
    v0 : float, lattice volume 1 / sum_j W over a full lattice (m^3); a
        particle of rest density rho0 has mass rho0 v0, so the initial lattice is
        exactly at rest density.
    gravity : (3,) float64, m/s^2.
    lo, hi : (3,) float64, inside of the container (m).
    open_top : bool.
    wall_friction : float in [0, 1].
    cfl, dt_min, dt_max : time-step controls (-, s, s).
    materials : Materials.
    object_group : (n_objects,) int, the bond group of each object: objects joined by
        ``bonded_to`` share one, so their particles bond at the start (None: own object).
    object_paths : tuple (per object) of (K, 4) keyframe arrays [t, dx, dy, dz] or None.
    heat : HeatModel or None.
    object_release : tuple (per object) of release times (s), 0 for objects free at start.
    object_velocity : (n_objects, 6) float64, each object's velocity and angular velocity
        (m/s, rad/s), applied at its release.
    emitters : sim.emitter.EmitterModel or None, the particles poured in by nozzles.
    solver : str, the pressure solver (sim/solvers/): "wcsph" or "dfsph".
    density_tolerance, divergence_tolerance : float, the incompressible solves' error
        bounds (-), see the scene keys of the same names.
    max_iterations : int, most iterations of either incompressible solve in one step.
    elasticity : str, "explicit" (sim/solids/elastic_forces.py), "implicit"
        (sim/solids/implicit_elastic.py) or "corotated" (sim/solids/corotated.py), the
        last two with ``dfsph``.
    elastic_tolerance : float, relative residual of the implicit elastic solve (-).
    elastic_iterations : int, most CG iterations of the implicit elastic solve.
    """

    spacing: float
    h: float
    v0: float
    gravity: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    open_top: bool
    wall_friction: float
    cfl: float
    dt_min: float
    dt_max: float
    materials: Materials
    object_group: np.ndarray = None
    object_paths: tuple = None
    heat: HeatModel = None
    object_release: tuple = None
    object_velocity: np.ndarray = None
    emitters: EmitterModel = None
    solver: str = "wcsph"
    density_tolerance: float = 5e-4
    divergence_tolerance: float = 1e-3
    max_iterations: int = 100
    elasticity: str = "explicit"
    elastic_tolerance: float = 1e-3
    elastic_iterations: int = 200

    @property
    def sound_speed(self):
        """Largest signal speed over the materials (m/s): sqrt(k) of the fluid EOS, and
        the elastic P-wave speed sqrt((lambda + 2 G) / rho0) of materials that can be
        elastic (Materials.can_be_elastic)."""
        m = self.materials
        return max(float(np.sqrt(m.gas_constant.max())), m.wave_speed)

    @property
    def wall_modulus(self):
        """Pressure modulus of the wall particles, 2 max(k rho0) (Pa); see boundary.py."""
        m = self.materials
        return float(2.0 * np.max(m.gas_constant * m.rest_density))

    @property
    def nu_max(self):
        """Largest kinematic viscosity (mu, or an elastic material's damping with
        explicit elasticity) / rho0 (m^2/s): the explicit diffusion bound of the time
        step (heat keeps its own bound by sub-cycling, sim/thermal/heat.py)."""
        m = self.materials
        nu = m.viscosity / m.rest_density
        if m.damping is not None and self.elasticity == "explicit":
            nu = np.maximum(nu, np.where(m.elastic, m.damping, 0.0) / m.rest_density)
        return float(np.max(nu))


class State:
    """Particle state as a structure of arrays, in the solver's (cell-sorted) order.

    Attributes (N particles)
    ------------------------
    x, v, a : (3, N) float64, position (m), velocity (m/s), acceleration (m/s^2);
        coordinate-major so that each coordinate is contiguous for the pair loops.
    mass : (N,) float64, kg.
    rho, delta, p : (N,) float64, density (kg/m^3), number density (1/m^3), pressure (Pa).
    mu : (N,) float64, dynamic viscosity (Pa s).
    pd, vol : (N,) float64, p / delta^2 (Pa m^6) and 1 / delta (m^3), per-step factors
        of the pair loops.
    contact : (N,) bool, per step: the particle has a neighbour outside its own body
        (always True for fluid; fluid.density).
    temperature : (N,) float64, K.
    material : (N,) int32, index into Materials.
    phase : (N,) int8, Phase codes (sphpipe/phases.py).
    object_id : (N,) int32, index of the scene object.
    body_id : (N,) int32, connected solid body, -1 for liquid.
    pid : (N,) int64, index of the particle in output order (stable over the run).
    movable : (N,) bool, False for particles the particle integrator must not move: held
        ones (fixed, clamped) and the particles of rigid bodies, which move with their body.
    held : (N,) bool, fixed, clamped or not yet released particles (True until a release):
        they stay put and out of rigid bodies; the one place this is kept.
    rigid_id : (N,) int32, index of the particle's rigid body (sim/solids/rigid.py), -1 for none.
    escaped : (N,) bool, True for splashes that went over the walls of an open tank
        (boundary.retire_escaped).
    waiting : (N,) bool, True for particles still waiting in an emitter (sim/fluid/emitter.py),
        parked outside the simulation.
    cells : (N,) int64, grid cell of each particle after the last sort.
    rest_rho : (N,) float64, rest density of the equation of state (kg/m^3), the
        material's (per particle, so that a phase change can move it with the particle).
    inv_diffusivity : (N,) float64, 1 / c of the material's heat diffusion constant
        (s/m^2), 1e300 where c = 0.
    stiff : (N,) float64 in [0, 1], share of the material's E a solid particle has (1 below
        t_solid, falling to 0 at t_melt; 0 for liquid).
    shield : (N,) float64 in [0, 1], stiff (1 - body_pressure): pairs of one body exert the
        share 1 - min(shield_i, shield_j) of their pressure on each other (fluid.forces).
    kappa, kappa_v : (N,) float64, the incompressible solver's last constant-density and
        divergence-free pressure factors p / delta^2 (Pa m^6, solvers/dfsph.py), carried
        through the sort as the next step's warm start; unused by WCSPH.
    p_sum : (N,) float64, DFSPH: the integral of the steps' pressure over the time since the
        last frame (Pa s), of which p is the mean (solvers/dfsph.py); unused by WCSPH.
    """

    # The registry: every per-particle array, once. name: (components, dtype, fill, kind)
    # with kind "carried" (follows the cell sort: reordering, checkpoints and frames
    # iterate these) or "derived" (recomputed from the carried ones after every sort).
    # Attributes are slots, so an array that is not registered here cannot be attached.
    FIELDS = {
        "x": (3, np.float64, 0.0, "carried"),
        "v": (3, np.float64, 0.0, "carried"),
        "a": (3, np.float64, 0.0, "carried"),
        "mass": (1, np.float64, 0.0, "carried"),
        "mu": (1, np.float64, 0.0, "carried"),
        "temperature": (1, np.float64, 0.0, "carried"),
        "material": (1, np.int32, 0, "carried"),
        "phase": (1, np.int8, 0, "carried"),
        "object_id": (1, np.int32, 0, "carried"),
        "body_id": (1, np.int32, -1, "carried"),
        "rigid_id": (1, np.int32, -1, "carried"),
        "pid": (1, np.int64, None, "carried"),
        "movable": (1, np.bool_, True, "carried"),
        "held": (1, np.bool_, False, "carried"),
        "escaped": (1, np.bool_, False, "carried"),
        "waiting": (1, np.bool_, False, "carried"),
        "rest_rho": (1, np.float64, 0.0, "carried"),
        "stiff": (1, np.float64, 0.0, "carried"),
        "shield": (1, np.float64, 0.0, "carried"),
        "inv_diffusivity": (1, np.float64, 1e300, "carried"),
        # pressure-solve warm starts (solvers/dfsph.py): last step's stiffness per particle
        "kappa": (1, np.float64, 0.0, "carried"),
        "kappa_v": (1, np.float64, 0.0, "carried"),
        # the frames' pressure under DFSPH: the steps' pressure times dt since the last frame
        "p_sum": (1, np.float64, 0.0, "carried"),
        "rho": (1, np.float64, 0.0, "derived"),
        "delta": (1, np.float64, 0.0, "derived"),
        "p": (1, np.float64, 0.0, "derived"),
        "pd": (1, np.float64, 0.0, "derived"),
        "vol": (1, np.float64, 0.0, "derived"),
        "contact": (1, np.bool_, True, "derived"),
        "cells": (1, np.int64, 0, "derived"),
    }
    # the same in the registry's terms (sim/registry.py): every array in the solver's order
    PARTICLE_ARRAYS = {k: (SOLVER, STATE if f[3] == "carried" else SCRATCH)
                       for k, f in FIELDS.items()}
    VEC = tuple(k for k, f in FIELDS.items() if f[0] == 3 and f[3] == "carried")
    SCALAR = tuple(k for k, f in FIELDS.items() if f[0] == 1 and f[3] == "carried")
    DERIVED = tuple(k for k, f in FIELDS.items() if f[3] == "derived")
    __slots__ = tuple(FIELDS)

    def __init__(self, n):
        for name, (comp, dtype, fill, _kind) in self.FIELDS.items():
            shape = (3, n) if comp == 3 else (n,)
            if name == "pid":
                arr = np.arange(n, dtype=dtype)
            else:
                arr = np.full(shape, fill, dtype=dtype)
            object.__setattr__(self, name, arr)

    @property
    def n(self):
        return self.x.shape[1]

    def in_output_order(self, name):
        """A copy of attribute ``name`` ordered by ``pid`` (the order written to disk);
        vectors come back as (N, 3)."""
        return by_pid(self.pid, getattr(self, name))


def object_motion(x, velocity, angular_velocity):
    """(3, N) velocities of an object's particles at x (3, N): its velocity plus its
    angular velocity about the centre of mass (the centroid: an object's particles have
    equal masses). Used at the start and at an object's release."""
    x = np.asarray(x, dtype=np.float64)
    arm = x - x.mean(axis=1, keepdims=True)
    w = np.asarray(angular_velocity, dtype=np.float64)
    return np.asarray(velocity, dtype=np.float64)[:, None] + np.cross(w, arm.T).T


def resolve_solver(name, materials, elasticity="explicit"):
    """The pressure solver a scene's ``simulation.solver`` names: ``auto`` is ``dfsph``
    unless a material can be elastic (Materials.can_be_elastic: also a solid while it
    softens) and the elasticity is explicit (schema: explicit
    elastic bodies bound the step by their P-wave speed under either solver, and WCSPH's
    step is the cheaper one); implicit elasticity is a part of ``dfsph``'s step."""
    if name != "auto":
        return name
    if elasticity in ("implicit", "corotated"):
        return "dfsph"
    # can_be_elastic: elastic materials, and solids that soften (elastic while they do)
    return "wcsph" if bool(np.any(materials.can_be_elastic)) else "dfsph"


def lattice_distances(s, h):
    """Distances (m) from a site of the cubic lattice of spacing s to every site within
    a cube reaching past h (the site itself included, at 0)."""
    m = int(math.ceil(h / s)) + 1
    r = np.arange(-m, m + 1) * s
    X, Y, Z = np.meshgrid(r, r, r, indexing="ij")
    return np.sqrt(X**2 + Y**2 + Z**2).ravel()


def lattice_volume(s, h):
    """1 / sum_j W(|x_j|, h) over an infinite cubic lattice of spacing s (m^3), with the
    density kernel W (Wendland C2, see fluid.py)."""
    return 1.0 / sum(wendland(float(di), h) for di in lattice_distances(s, h))


def build(loaded):
    """Model, initial state and boundary particle positions for a loaded scene.

    Raises SceneError for objects outside the container, objects with no particle,
    meshes that cannot be read, a scene larger than this machine's memory (checked
    before anything is sampled: sim/budget.py) and heat settings that do nothing.
    """
    sc = loaded.scene
    sim = sc.simulation
    s = sim.particle_spacing
    h = sim.smoothing_ratio * s
    lo = np.array(sc.container.min, dtype=np.float64)
    hi = np.array(sc.container.max, dtype=np.float64)
    # every object inside the container, and the whole scene within this machine's
    # memory, before anything is sampled or allocated (sim/budget.py)
    tol = 1e-9 * max(1.0, float(np.abs(hi - lo).max()))
    bounds = []
    for oid, obj in enumerate(sc.objects):
        try:
            olo, ohi, _ = shape_bounds(obj, loaded.resolve)
        except SceneError as e:
            raise SceneError(f"{loaded.path}: objects[{oid}].file: {e}") from None
        if np.any(olo < lo - tol) or np.any(ohi > hi + tol):
            raise SceneError(
                f"{loaded.path}: objects[{oid}] ('{obj.name}'): expected inside the container "
                f"{list(map(float, lo))}..{list(map(float, hi))}, but it spans "
                f"{[round(float(v), 6) for v in olo]}..{[round(float(v), 6) for v in ohi]}")
        bounds.append((olo, ohi))
    why = budget.refusal(sc, bounds, wall_layers(s, h))
    if why:
        raise SceneError(f"{loaded.path}: {why}")
    names = tuple(sc.materials)
    mat = [sc.materials[k] for k in names]
    lam_g = [lame(m.youngs_modulus, m.poisson_ratio) for m in mat]
    mats = Materials(
        names=names,
        # every plain key as it is (TABLE_KEYS), then the derived tables
        tables={key: np.array([getattr(m, key) for m in mat], dtype=_dtype(key))
                for key in TABLE_KEYS},
        # derived, under the scene key's name: the scene's viscosity plus the numerical one
        viscosity=np.array([
            m.viscosity + m.rest_density * sim.artificial_viscosity * h
            * math.sqrt(m.gas_constant) / 10.0 for m in mat]),
        elastic=np.array([m.phase == "elastic" for m in mat]),
        lame_lambda=np.array([lg[0] for lg in lam_g]),
        shear_modulus=np.array([lg[1] for lg in lam_g]),
        rigid=np.array([m.phase == "rigid" for m in mat]),
        body_pressure=np.array([
            m.body_pressure if m.body_pressure is not None
            else (1.0 if m.melting_point is not None else 0.0) for m in mat]),
        solid_kind=np.array([{"liquid": 0, "elastic": Phase.ELASTIC, "rigid": Phase.RIGID}[
            m.phase] for m in mat], dtype=np.int8),
        t_melt=np.array([np.inf if m.melting_point is None else m.melting_point
                         for m in mat]),
        t_solid=np.array([np.inf if m.melting_point is None else (
            m.solidification_point if m.solidification_point is not None
            else m.melting_point) for m in mat]),
    )
    # bond groups: objects joined by bonded_to (either direction) share one
    group = list(range(len(sc.objects)))

    def root(i):
        while group[i] != i:
            i = group[i]
        return i

    obj_names = [o.name for o in sc.objects]
    for i, obj in enumerate(sc.objects):
        for other in obj.bonded_to:
            a, b = root(i), root(obj_names.index(other))
            group[max(a, b)] = min(a, b)
    groups = np.array([root(i) for i in range(len(sc.objects))], dtype=np.int64)
    paths = tuple(None if o.path is None else np.array(o.path, dtype=np.float64)
                  for o in sc.objects)
    v0 = lattice_volume(s, h)
    diff = mats.diffusivity

    def intervals(sched):
        return None if sched is None else tuple((float(a), float(b)) for a, b in sched)

    sources = tuple(HeatSourceModel(np.array(hs.min, dtype=np.float64),
                                    np.array(hs.max, dtype=np.float64), float(hs.temperature),
                                    intervals(hs.schedule)) for hs in sc.heat_sources)
    heat = HeatModel(enabled=bool(diff.max() > 0 or sc.heat.surface_cooling > 0 or sources),
                     diffusivity_max=float(diff.max()), sources=sources,
                     surface_cooling=float(sc.heat.surface_cooling),
                     ambient_temperature=float(sc.heat.ambient_temperature),
                     cooling_intervals=intervals(sc.heat.cooling_schedule))
    model = Model(spacing=s, h=h, v0=v0, gravity=np.array(sim.gravity, dtype=np.float64),
                  lo=lo, hi=hi, open_top=sc.container.open_top,
                  wall_friction=sc.container.wall_friction, cfl=sim.cfl,
                  dt_min=sim.dt_min, dt_max=sim.dt_max, materials=mats,
                  solver=resolve_solver(sim.solver, mats, sim.elasticity),
                  elasticity=sim.elasticity,
                  elastic_tolerance=(sim.elastic_tolerance if sim.elastic_tolerance is not None
                                     else schema.ELASTIC_TOLERANCE.get(sim.elasticity, 1e-3)),
                  elastic_iterations=sim.elastic_iterations,
                  density_tolerance=sim.density_tolerance,
                  divergence_tolerance=sim.divergence_tolerance,
                  max_iterations=sim.max_iterations,
                  object_group=groups, object_paths=paths, heat=heat,
                  object_release=tuple(float(o.release_time) for o in sc.objects),
                  object_velocity=np.array([list(o.velocity) + list(o.angular_velocity)
                                            for o in sc.objects], dtype=np.float64))

    taken = set()
    parts = []
    for oid, obj in enumerate(sc.objects):
        try:
            I, X, _ = sample_object(obj, lo, s, loaded.resolve)
        except SceneError as e:
            raise SceneError(f"{loaded.path}: objects[{oid}].file: {e}") from None
        # sites closer than s/2 to a wall would overlap the wall particles
        near = np.any(X < lo + 0.5 * s - tol, axis=1) | np.any(X > hi - 0.5 * s + tol, axis=1)
        I, X = I[~near], X[~near]
        keys = [tuple(row) for row in I]
        fresh = np.array([k not in taken for k in keys], dtype=bool)
        taken.update(keys)
        X = X[fresh]
        if len(X) == 0:
            raise SceneError(
                f"{loaded.path}: objects[{oid}] ('{obj.name}'): no lattice site inside it at "
                f"particle spacing {s:g} m (too small, or covered by earlier objects)")
        parts.append((oid, obj, X))

    n_obj = sum(len(X) for _, _, X in parts)
    emitted = emitter_particles(sc.emitters, s, n_obj)
    if emitted is not None:
        # emitters count as objects after the scene's (object ids, bond groups, ...)
        ne, no = len(sc.emitters), len(sc.objects)
        model = dataclasses.replace(
            model, emitters=emitted,
            object_group=np.concatenate([groups, no + np.arange(ne)]),
            object_paths=paths + (None,) * ne,
            object_release=model.object_release + (0.0,) * ne,
            object_velocity=np.vstack([model.object_velocity, np.zeros((ne, 6))]))
    st = State(n_obj + (0 if emitted is None else emitted.n))

    def fill(sl, m, temperature, oid):
        st.temperature[sl] = temperature
        st.material[sl] = m
        st.mass[sl] = mats.rest_density[m] * v0
        st.rest_rho[sl] = mats.rest_density[m]
        st.inv_diffusivity[sl] = 1.0 / diff[m] if diff[m] > 0 else 1e300
        st.mu[sl] = mats.viscosity[m]
        st.object_id[sl] = oid

    k = 0
    for oid, obj, X in parts:
        m = names.index(obj.material)
        sl = slice(k, k + len(X))
        st.x[:, sl] = X.T
        st.v[:, sl] = object_motion(X.T, obj.velocity, obj.angular_velocity)
        fill(sl, m, obj.temperature, oid)
        if obj.fixed:
            st.movable[sl] = False
        elif obj.release_time > 0:
            st.movable[sl] = False  # hangs until its release (Solver.release)
            st.v[:, sl] = 0.0
        elif obj.clamp is not None:
            c0, c1 = (np.asarray(c, dtype=np.float64) for c in obj.clamp)
            st.movable[sl] = ~np.all((X >= c0) & (X <= c1), axis=1)
        k += len(X)
    if emitted is not None:
        # emitters' particles, object ids after the objects'; Emitters parks them
        for e, em in enumerate(sc.emitters):
            sl = n_obj + np.flatnonzero(emitted.emitter == e)
            fill(sl, names.index(em.material), em.temperature, len(sc.objects) + e)
        st.x[:, n_obj:] = emitted.site
        st.movable[n_obj:] = False
        st.waiting[n_obj:] = True
        ext = 0.5 * s - tol
        bad = np.flatnonzero(np.any(emitted.site.T < lo + ext, axis=1)
                             | np.any(emitted.site.T > hi - ext, axis=1))
        if len(bad):
            e = int(emitted.emitter[bad[0]])
            raise SceneError(f"{loaded.path}: emitters[{e}] ('{sc.emitters[e].name}'): "
                             "expected its outlet disc inside the container, at least half a "
                             "spacing from the walls")
    from .thermal.phase import classify
    classify(st.temperature, st.material, mats.t_melt, mats.t_solid, mats.solid_kind,
             mats.body_pressure, st.phase, st.stiff, st.shield)
    bx = wall_particles(lo, hi, s, wall_layers(s, h), sc.container.open_top)
    _check_heat(loaded, model, st, bx)
    return model, st, bx


def _check_heat(loaded, model, st, bx):
    """Refuse heat settings that would silently do nothing: a source whose box holds no
    wall particle and no held particle (a source heats the walls and the fixed objects
    inside it, nothing else), and a material with a melting point whose temperature can
    never change (diffusivity 0, no surface cooling, no source holding its particles)."""
    sc, path = loaded.scene, loaded.path
    held = ~st.movable & ~st.waiting
    wall = np.asarray(bx, dtype=np.float64).reshape(-1, 3).T
    held_by_source = np.zeros(st.n, dtype=bool)
    for i, (src, hs) in enumerate(zip(model.heat.sources, sc.heat_sources)):
        walls = np.all((wall >= src.lo[:, None]) & (wall <= src.hi[:, None]), axis=0)
        mine = held & np.all((st.x >= src.lo[:, None]) & (st.x <= src.hi[:, None]), axis=0)
        held_by_source |= mine
        if not walls.any() and not mine.any():
            raise SceneError(
                f"{path}: heat_sources[{i}] ('{hs.name}'): its box holds no wall particle and "
                "no fixed object's particle, so it would heat nothing (a source heats the "
                "container's wall particles and the fixed objects inside it); reach into a "
                f"wall (the floor is below z = {sc.container.min[2]} m) or cover a fixed object")
    if sc.heat.surface_cooling > 0:
        return
    for m, (name, mat) in enumerate(sc.materials.items()):
        if mat.melting_point is None or mat.diffusivity > 0:
            continue
        if np.any(st.material == m) and not np.any(held_by_source & (st.material == m)):
            raise SceneError(
                f"{path}: materials.{name}.diffusivity: expected > 0 for a material with a "
                "melting_point: at 0 it neither takes nor gives heat, so its temperature "
                "never changes and it never melts or freezes")


__all__ = ["Model", "Materials", "State", "build", "PHASE_LIQUID",
           "PHASE_ELASTIC", "PHASE_RIGID", "PHASE_BOUNDARY"]
