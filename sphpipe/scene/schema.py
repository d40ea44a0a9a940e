"""The declarative scene schema: every key, its type, range, unit and meaning in one place.

Validated with pydantic (unknown keys rejected, types and ranges checked); the scene
reference page ``docs/scene.md`` is generated from these classes by
``python -m sphpipe.scene.docs`` and a test keeps the committed page in sync.
Cross-field checks (an object's material exists, objects lie inside the container)
live in :mod:`sphpipe.scene.load` because they need the whole scene.
"""

import math
from typing import Annotated, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, Strict, field_validator

# Strict numbers: TOML has real numbers, so a string or a boolean where a number
# belongs is a mistake to report, not to coerce (integers are still accepted).
# Every number is finite (inf and nan are refused, except where a field says inf means
# "never"), and every coordinate, velocity and size lies within +-LIMIT: a scene value
# beyond it is a typo, and arithmetic on it would overflow (issue 18's fuzzing: 1e300
# in a corner raised OverflowError in the build).
LIMIT = 1e6
# zero-energy-mode control of every elastic path (sim/solids/implicit_elastic.py), measured
# on the clamped cantilevers of tests/test_elastic_bending.py and tests/test_corotated.py
# (0.5 left a bar four particles thick 24% too soft)
ZERO_ENERGY_CONTROL = 1.0
# the elastic solves' relative residual by `elasticity` where the scene names none
# (Simulation.elastic_tolerance says what was measured)
ELASTIC_TOLERANCE = {"implicit": 1e-3, "corotated": 1e-4}
Float = Annotated[float, Strict()]
Coord = Annotated[float, Strict(), Field(ge=-LIMIT, le=LIMIT)]
Vec3 = tuple[Coord, Coord, Coord]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=False, allow_inf_nan=False)


class Simulation(_Strict):
    """Time, resolution and numerical settings."""

    duration: Float = Field(
        gt=0, le=1e4,
        description="Simulated time (s). Frames are written at t = k / fps; the run ends at "
                    "the last frame time not after the duration.")
    fps: Float = Field(30.0, gt=0, le=10000, description="Output frames per simulated second (1/s).")
    particle_spacing: Float = Field(
        gt=0, le=10,
        description="Lattice spacing of the initial particles (m); divided by `--scale`.")
    smoothing_ratio: Float = Field(
        2.0, ge=1.5, le=4.0,
        description="Kernel support radius h as a multiple of the particle spacing (-).")
    gravity: Vec3 = Field((0.0, 0.0, -9.81), description="Gravitational acceleration (m/s^2); z is up by default.")
    solver: Literal["auto", "wcsph", "dfsph"] = Field(
        "auto",
        description="Pressure solver. `wcsph`: weakly compressible SPH, p = k (rho - rho0) "
                    "(Solenthaler 2007, Eq. 9), its step bound by the speed of sound sqrt(k). "
                    "`dfsph`: divergence-free SPH (Bender & Koschier 2015, 2017), incompressible "
                    "to `density_tolerance`, its step bound by the flow speed; `gas_constant` "
                    "then only sets the stiffness of body-body contact and of elastic "
                    "materials' step bound. `auto`: `dfsph`, unless a material can be elastic "
                    "(`phase = \"elastic\"`, or a solid that softens between its "
                    "`solidification_point` and `melting_point`) and `elasticity` is "
                    "`explicit`: explicit elastic "
                    "bodies bound either solver's step by their P-wave speed, and there WCSPH's "
                    "cheaper step is faster (measured on fig01_merge: dfsph 1.33x WCSPH's "
                    "time, the same steps).")
    cfl: Float = Field(
        0.4, gt=0, le=1.0,
        description="CFL number: dt <= cfl * spacing / (sqrt(k) + max|v|) with `wcsph`, "
                    "dt <= cfl * spacing / max|v| with `dfsph` (-).")
    density_tolerance: Float = Field(
        5e-4, gt=0, le=0.1,
        description="`dfsph`: largest mean relative density error the constant-density solve "
                    "leaves, (rho - rho0) / rho0 averaged over the compressed particles (-).")
    divergence_tolerance: Float = Field(
        1e-3, gt=0, le=10.0,
        description="`dfsph`: largest mean relative density change rate the divergence-free "
                    "solve leaves, times dt: (D rho / Dt) dt / rho0 (-), as SPlisHSPlasH's "
                    "maxErrorV (in per cent of rho0 per second, times dt there).")
    max_iterations: Annotated[int, Strict()] = Field(
        100, ge=1, le=10000,
        description="`dfsph`: most iterations of either solve in one step (-); a solve that "
                    "stops there leaves its error in the frame attributes.")
    elasticity: Literal["explicit", "implicit", "corotated"] = Field(
        "explicit",
        description="Elastic forces. `explicit`: evaluated at the start of each step "
                    "(Solenthaler 2007), so elastic bodies bound the step by their P-wave "
                    "speed sqrt((lambda + 2G) / rho0). `implicit`: one backward-Euler step of "
                    "the same strain energy, solved by conjugate gradients on the bond graph, "
                    "with the materials' `zero_energy_control`, and the stiffness of elastic "
                    "bodies' contact with walls and other bodies in the same solve: neither "
                    "the P-wave nor the contact speed then bounds the step (rigid bodies' "
                    "contact still does). `corotated`: the corotated energy with Kugelstadt "
                    "et al. 2021's splitting: the stretch part solved with a sparse Cholesky "
                    "factor per body made once and reused, the volume part and the contact "
                    "stiffness by conjugate gradients, the `zero_energy_control` inside the "
                    "factor; no plasticity (no finite `elastic_limit`). `implicit` and "
                    "`corotated` need `solver = \"dfsph\"` or `auto`, which then picks it.")
    elastic_tolerance: Union[Float, None] = Field(
        None, gt=0, le=0.1,
        json_schema_extra={"default_text": "1e-3 (`implicit`), 1e-4 (`corotated`)"},
        description="`implicit` and `corotated` elasticity: relative residual the "
                    "conjugate-gradient solve leaves, against the step's load (-). Default "
                    "1e-3 with `implicit` (measured: 1e-2 took 40% fewer iterations on "
                    "fig01_merge but let a dropped E = 1e7 Pa block bounce off the floor "
                    "at 2 m/s), 1e-4 with `corotated` (docs/physics.md says why).")
    elastic_iterations: Annotated[int, Strict()] = Field(
        200, ge=1, le=10000,
        description="`implicit` elasticity: most conjugate-gradient iterations in one step (-).")
    artificial_viscosity: Float = Field(
        0.1, ge=0, le=2.0,
        description="Numerical viscosity alpha (Monaghan 1992): adds the kinematic viscosity "
                    "alpha h c / 10 to every fluid, which scales with resolution and keeps "
                    "weakly compressible SPH stable (-). 0 leaves only the material viscosity.")
    dt_max: Float = Field(1e-3, gt=0, le=1.0, description="Largest time step (s).")
    dt_min: Float = Field(
        1e-7, gt=0, le=1.0,
        description="Smallest time step (s); a step that needs less stops the run as a blow-up.")
    checkpoint_every: Annotated[int, Strict()] = Field(
        10, ge=0, le=1000000,
        description="Frames between checkpoints (OUT.h5.ckpt: the whole solver state, from "
                    "which `sphpipe simulate --resume OUT.h5` goes on and gives the frames an "
                    "uninterrupted run gives, bit for bit); also written when SIGINT or SIGTERM "
                    "stops the run, and removed when it completes. 0: only on a stop (-).")

    @property
    def frame_count(self):
        """Frames of the run: t = 0 and every 1/fps up to the duration."""
        return int(math.floor(self.duration * self.fps + 1e-9)) + 1


class Container(_Strict):
    """The box the scene happens in; its walls are layers of boundary particles."""

    min: Vec3 = Field(description="Lower corner of the inside of the box (m).")
    max: Vec3 = Field(description="Upper corner of the inside of the box (m).")
    open_top: Annotated[bool, Strict()] = Field(True, description="Leave out the top wall (+z side).")
    wall_friction: Float = Field(
        0.0, ge=0.0, le=1.0,
        description="Share of the fluid viscosity acting against the walls: 0 free slip, 1 full (-).")


class Material(_Strict):
    """Physical attributes shared by the particles of a material."""

    rest_density: Float = Field(gt=0, le=1e5, description="Rest density rho0 (kg/m^3).")
    gas_constant: Float = Field(
        gt=0, le=1e9,
        description="Stiffness k of p = k (rho - rho0) (m^2/s^2); sqrt(k) is the speed of "
                    "sound. Required for every material: for a liquid it is the equation of "
                    "state of `wcsph` (with `dfsph` it only bounds contact); for an elastic or "
                    "rigid material it is the stiffness of contact with other bodies, walls "
                    "and liquid (and, with `body_pressure`, of pressure inside the body).")
    viscosity: Float = Field(
        0.0, ge=0, le=1e6,
        description="Dynamic viscosity mu (Pa s) of the SPH viscosity force (Mueller 2003, Eq. 8). "
                    "Its explicit step bound is dt <= 0.125 s^2 rho / mu (s the spacing): 1 Pa s "
                    "of water at 1 cm caps dt at 12.5 ms; `dfsph` integrates a liquid's "
                    "viscosity implicitly where that bound would be the least.")
    surface_tension: Float = Field(
        0.0, ge=0, le=100,
        description="Surface tension coefficient gamma of Akinci et al. 2013 (cohesion and "
                    "curvature forces between the material's liquid particles; SPlisHSPlasH's "
                    "`surfaceTension`, same meaning). Its accelerations do not depend on the "
                    "spacing (a neighbour at h/2 pulls with gamma rho0 v / (2 pi h^3), v the "
                    "particle volume: 19 m/s^2 per unit gamma for water at the default smoothing "
                    "ratio), so the rim a puddle keeps is a number of spacings "
                    "that grows with resolution. Liquids of two materials use the mean of "
                    "their gammas. 0: off. Typical: 0.1 to 2.")
    adhesion: Float = Field(
        0.0, ge=0, le=1000,
        description="Adhesion coefficient beta of Akinci et al. 2013: the pull of the "
                    "material's liquid particles towards walls and solid particles (elastic "
                    "or rigid, which take the opposite force); SPlisHSPlasH's "
                    "`surfaceTensionBoundary`. Higher spreads the liquid over what it touches "
                    "(a wetting liquid); 0: off. A wall neighbour at 3h/4 pulls with "
                    "0.007 beta rho0 v / (sqrt(2) h^3), 0.6 m/s^2 per unit beta for water at the "
                    "default smoothing ratio; typical: 1 to 50.")
    phase: Literal["liquid", "elastic", "rigid"] = Field(
        "liquid", description="`liquid` (SPH fluid), `elastic` (bonded elastic body, "
                              "Solenthaler 2007 §Elastic Bodies; the keys below apply to it) or "
                              "`rigid` (rigid body, §Rigid Bodies after Baraff 1997).")
    youngs_modulus: Float = Field(1e5, gt=0, le=1e12, description="Young's modulus E (Pa).")
    poisson_ratio: Float = Field(0.3, ge=0, lt=0.5, description="Poisson's ratio nu (-).")
    elastic_limit: Float = Field(
        float("inf"), allow_inf_nan=True, gt=0, description="Von Mises yield strain (-): above it the strain "
                                        "flows into plastic strain; default: never.")
    plastic_limit: Float = Field(
        float("inf"), allow_inf_nan=True, gt=0, description="Largest plastic strain (von Mises norm, -).")
    creep: Float = Field(
        100.0, gt=0, le=1e6, description="Rate at which the excess over the elastic limit "
                                         "becomes plastic (1/s; creep * dt per step, at most 1).")
    damping: Float = Field(
        0.0, ge=0, le=1e9, description="Viscosity of the solid on its Green strain rate "
                                        "(Pa s, Kelvin-Voigt); 0: undamped. It bounds the step "
                                        "like a viscosity: dt <= 0.125 s^2 rho / damping "
                                        "(explicit, on either solver).")
    fracture_limit: Float = Field(
        float("inf"), allow_inf_nan=True, gt=1, description="Bond stretch ratio |r_ij| / |x_ij| at which a bond "
                                        "breaks (-); default: never.")
    diffusivity: Float = Field(
        0.0, ge=0, le=10.0,
        description="Heat diffusion constant c of Solenthaler 2007 Eq. 21 (m^2/s); 0: the "
                    "material neither takes nor gives heat (refused with a `melting_point`, "
                    "which it could then never reach, unless `[heat] surface_cooling` is on or "
                    "a heat source holds its particles). Real materials are 1e-7 to 1e-4; "
                    "animations use more so that melting happens within seconds.")
    melting_point: Float | None = Field(
        None, gt=0, le=1e5, json_schema_extra={"default_text": "none: no phase change"},
        description="t_melt (K): above it a particle is liquid (Solenthaler 2007 §Phase "
                    "Changes, Fig. 5). With it, `phase` is the state below "
                    "`solidification_point` (elastic or rigid); default: no phase change.")
    solidification_point: Float | None = Field(
        None, gt=0, le=1e5, json_schema_extra={"default_text": "`melting_point`"},
        description="t_solid (K), at most t_melt: below it a particle is solid (`phase`); in "
                    "between it is elastic with E falling linearly to 0 at t_melt. Equal to "
                    "t_melt: straight from solid to liquid. Default: t_melt.")
    body_pressure: Float | None = Field(
        None, ge=0, le=1,
        json_schema_extra={"default_text": "1 with a `melting_point`, else 0"},
        description="Share of the SPH pressure acting between particles of one body (-). "
                    "The paper applies it in full; then the body is stiffer than E by about "
                    "k rho0. Default: 1 for a material with a melting_point (measured: a body "
                    "refrozen from a liquid without it sags and shakes through the SPH "
                    "gradient's zero-energy modes), else 0 (the stiffness is E alone).")
    zero_energy_control: Float = Field(
        ZERO_ENERGY_CONTROL, ge=0, le=100,
        description="Stiffness gamma of the zero-energy-mode term (every `elasticity`) "
                    "gamma E v / 2 sum_j w_ij |F_i x_ij - r_ij|^2 (the non-affine part of the "
                    "bonds' deformation, which the SPH strain does not see: it makes bars a "
                    "few particles thick bend too easily), in units of E (-). It changes no "
                    "affine deformation; 0 leaves it out.")
    gradient_correction: Annotated[bool, Strict()] = Field(
        True, description="Bonet-Lok kernel-gradient correction of grad u (beyond the paper: "
                          "exact for affine deformation at surfaces too; measured in tests).")
    color: str | None = Field(
        None, min_length=1, json_schema_extra={"default_text": "by phase: water blue, "
                                               "elastic amber, rigid grey"},
        description="Colour of the material's surface in images with `render.color_by = "
                    "\"material\"` (a matplotlib colour: a name such as `\"tan\"` or "
                    "`\"#d9a441\"`).")
    # render_only: the renderer's key, not a table of the simulation's Materials (every
    # other plain number or bool key is one, by its name: sim/model.py, table_keys)
    opacity: Float = Field(
        1.0, gt=0, le=1, json_schema_extra={"render_only": True}, description="Opacity of the material's surface in images (-); below "
                                     "1 shows what is inside it (a solid melting in a pool).")

    @field_validator("color")
    @classmethod
    def _known_colour(cls, v):
        if v is not None:
            from matplotlib.colors import is_color_like

            if not is_color_like(v):
                raise ValueError(f"{v!r} is not a colour name or #rrggbb")
        return v


class _ObjectBase(_Strict):
    name: str = Field(min_length=1, description="Unique name of the object.")
    material: str = Field(min_length=1, description="Key of an entry in `[materials]`.")
    velocity: Vec3 = Field((0.0, 0.0, 0.0), description="Initial velocity (m/s).")
    angular_velocity: Vec3 = Field(
        (0.0, 0.0, 0.0), description="Initial angular velocity about the object's centre "
                                     "of mass (rad/s), added to `velocity`.")
    temperature: Float = Field(293.15, gt=0, le=1e5, description="Initial temperature (K).")
    fixed: Annotated[bool, Strict()] = Field(
        False, description="Hold all of the object's particles in place (a static obstacle).")
    release_time: Float = Field(
        0.0, ge=0, le=1e4,
        description="Time (s) at which the object is let go: until then it hangs where it is, "
                    "held; then it moves with its `velocity` and `angular_velocity`: blobs dropped "
                    "one after another (a jet poured over time is an `[[emitters]]` nozzle).")
    clamp: tuple[Vec3, Vec3] | None = Field(
        None, json_schema_extra={"default_text": "none: nothing held"}, description="Box [min, max] (m): the object's particles inside it are held in "
                          "place, e.g. the clamped end of a cantilever (they stay bonded to "
                          "the rest of the body).")
    bonded_to: list[str] = Field(
        [], description="Names of other solid objects bonded to this one at the start "
                        "(where their particles are within h), making one body: a rigid "
                        "core in an elastic shell, or rigid and elastic parts of one object.")
    path: list[tuple[Coord, Coord, Coord, Coord]] | None = Field(
        None, min_length=1, json_schema_extra={"default_text": "none: moved by forces"},
        description="Keyframes [t, dx, dy, dz] (s, m): a kinematic object, moved by this "
                    "displacement from its start position (piecewise linear, held before "
                    "the first and after the last key). It pushes fluid and bodies and is "
                    "not pushed. Its material must be rigid.")


class BoxObject(_ObjectBase):
    """An axis-aligned box filled with particles."""

    shape: Literal["box"] = Field(description="`box`")
    min: Vec3 = Field(description="Lower corner (m).")
    max: Vec3 = Field(description="Upper corner (m).")


class SphereObject(_ObjectBase):
    """A ball filled with particles."""

    shape: Literal["sphere"] = Field(description="`sphere`")
    center: Vec3 = Field(description="Centre (m).")
    radius: Float = Field(gt=0, le=LIMIT, description="Radius (m).")


class CylinderObject(_ObjectBase):
    """A solid circular cylinder filled with particles."""

    shape: Literal["cylinder"] = Field(description="`cylinder`")
    center: Vec3 = Field(description="Centre of the cylinder, at mid-height (m).")
    radius: Float = Field(gt=0, le=LIMIT, description="Radius (m).")
    height: Float = Field(gt=0, le=LIMIT, description="Length along the axis (m).")
    axis: Literal["x", "y", "z"] = Field("z", description="Axis direction.")


class MeshObject(_ObjectBase):
    """A closed triangle mesh (OBJ, PLY or STL) filled with particles on the lattice."""

    shape: Literal["mesh"] = Field(description="`mesh`")
    file: str = Field(min_length=1, description="Mesh file, relative to the scene file.")
    scale: Float = Field(1.0, gt=0, le=LIMIT, description="Uniform scale applied first (-).")
    rotate: Vec3 = Field(
        (0.0, 0.0, 0.0),
        description="Rotation about x, then y, then z (degrees), applied after scaling.")
    translate: Vec3 = Field((0.0, 0.0, 0.0), description="Translation applied last (m).")


SceneObject = Annotated[
    Union[BoxObject, SphereObject, CylinderObject, MeshObject], Field(discriminator="shape")
]


Int = Annotated[int, Strict()]


class Render(_Strict):
    """`[render]`: how `sphpipe render` and `sphpipe run` draw the frames. Every key is
    optional; the camera is fitted to the whole sequence (along the `camera` preset's
    direction) unless `camera_position` is set. Angles: the azimuth is measured about the
    z axis from the front (the camera on the -y side) towards +x, counter-clockwise seen
    from above; the elevation is the camera's height angle above the horizontal through
    the focal point. The command line's `--camera`, `--azimuth`, `--elevation`,
    `--distance`, `--camera-position` and `--focal-point` override these keys."""

    resolution: tuple[Annotated[Int, Field(ge=16, le=8192, multiple_of=2)],
                      Annotated[Int, Field(ge=16, le=8192, multiple_of=2)]] = Field(
        (1280, 720), description="Image width and height (pixels; even, 16 to 8192: the "
                                 "MP4 encoder needs even sizes).")
    color_by: Literal["auto", "temperature", "material", "phase", "object"] = Field(
        "auto", description="What the surface colour shows: temperature (a colormap over "
                            "`temperature_range`), material (each material's `color`), phase, "
                            "or object; `auto` is temperature when the objects start at "
                            "different temperatures, else material.")
    colormap: str = Field("coolwarm", min_length=1,
                          description="Named matplotlib colormap for the temperature.")
    temperature_range: tuple[Annotated[Float, Field(gt=0, le=1e5)], Annotated[Float, Field(gt=0, le=1e5)]] | None = Field(
        None, json_schema_extra={"default_text": "the objects' initial temperatures"},
        description="Fixed colour range (K), so colours do not flicker between frames; "
                          "default: the objects' initial temperatures, widened to 10 K at least.")
    camera: Literal["oblique", "front", "side", "top"] = Field(
        "oblique", description="Direction the fitted camera looks from: `oblique` (from the "
                               "front, a little from the right and above: azimuth 19.3, "
                               "elevation 27.4 degrees), `front` (azimuth 0, elevation 10), "
                               "`side` (from +x: azimuth 90, elevation 10) or `top` "
                               "(straight down, +y up in the image).")
    azimuth: Float = Field(
        0.0, ge=-360, le=360, description="Turn of the camera about the vertical through "
                                          "the focal point from the view `camera` or "
                                          "`camera_position` gives (degrees).")
    elevation: Float = Field(
        0.0, ge=-360, le=360, description="Tilt of the camera from that view: added to its "
                                          "elevation, which stays within -90 to 90 (degrees).")
    distance: Float | None = Field(
        None, gt=0, le=LIMIT, json_schema_extra={"default_text": "fitted"},
        description="Camera distance from the focal point (m); default: the fitted one (as "
                    "close as shows the action whole), or that of `camera_position`.")
    camera_position: Vec3 | None = Field(
        None, json_schema_extra={"default_text": "fitted to the frames"},
        description="Camera position (m), in place of the `camera` preset's fitted one; "
                    "default: fitted to the action.")
    focal_point: Vec3 | None = Field(
        None, json_schema_extra={"default_text": "the action's centre"},
        description="Point the camera looks at (m); default: the centre of the action's "
                    "extent (its largest connected clusters, without isolated drops).")
    view_up: Vec3 = Field((0.0, 0.0, 1.0), description="Up direction of the image (-).")
    shadows: Annotated[bool, Strict()] = Field(
        True, description="Shadows of the surfaces on the floor (projected from the key light).")
    clip: Annotated[bool, Strict()] = Field(
        False, description="Cut-away view: the half of the scene nearest the camera is cut off "
                           "at a vertical plane through the middle of the action, and the "
                           "particles on the cut are drawn, coloured like the surface "
                           "(Solenthaler 2007 Fig. 11).")
    see_through: Annotated[bool, Strict()] = Field(
        True, description="A liquid with a solid under its surface (the solid's own surface, "
                          "from `reconstruct --by phase`, or its particles where one surface "
                          "holds both) is drawn translucent, so that the solid shows, unless "
                          "the liquid's material sets `opacity`; false: opaque (`--opaque`).")
    movie_fps: Float | None = Field(
        None, gt=0, le=240, json_schema_extra={"default_text": "the scene's `fps`"},
        description="Frames per second of the MP4; default: the scene's `fps`.")


Schedule = list[tuple[Float, Float]]


class HeatSource(_Strict):
    """`[[heat_sources]]`: a box (a plate, a face of the container) held at a temperature,
    on a schedule. Wall particles inside the box exchange heat with what touches them;
    fixed objects' particles inside it take its temperature. Nothing else is heated: a
    box that holds neither (around a free object, a plate inside the container that does
    not reach into a wall's particle layers) is refused."""

    name: str = Field(min_length=1, description="Name of the source.")
    min: Vec3 = Field(description="Lower corner of the box (m).")
    max: Vec3 = Field(description="Upper corner of the box (m).")
    temperature: Float = Field(gt=0, le=1e5, description="Temperature it holds (K).")
    schedule: Schedule | None = Field(
        None, json_schema_extra={"default_text": "always on"},
        description="On intervals [[start, end], ...] (s); default: always on. "
                          "Heating until cooling is turned on: a hot source on [0, t] and a "
                          "cold one on [t, 1e9] over the same box.")


class Emitter(_Strict):
    """`[[emitters]]`: a nozzle that pours liquid into the scene over time. Its outlet is a
    disc across the jet; every time the last layer has moved one particle spacing away, a
    new layer of particles on the lattice of the disc enters with the jet velocity
    (SPlisHSPlasH's emitters work the same way). Its particles exist from the start and
    wait, out of the simulation, until their layer is due; in the frames they have phase
    4 and sit at their place in the outlet."""

    name: str = Field(min_length=1, description="Name of the emitter, unique among objects "
                                                "and emitters.")
    material: str = Field(min_length=1, description="Key of an entry in `[materials]`.")
    center: Vec3 = Field(description="Centre of the outlet disc (m); inside the container.")
    radius: Float = Field(gt=0, le=LIMIT, description="Radius of the outlet disc (m); a disc smaller "
                                            "than half a spacing emits one particle a layer.")
    velocity: Vec3 = Field(description="Jet velocity (m/s), also the jet direction (not zero).")
    temperature: Float = Field(293.15, gt=0, le=1e5,
                               description="Temperature of the emitted liquid (K); at least "
                                           "the material's melting point, if it has one.")
    start: Float = Field(0.0, ge=0, le=1e4, description="Time the first layer leaves (s).")
    stop: Float = Field(gt=0, le=1e4, description="Time after which no layer leaves (s); "
                                                  "layers leave at start + k spacing / |velocity| "
                                                  "up to and including stop.")


class HeatSettings(_Strict):
    """`[heat]`: ambient cooling of the free surface (heat sources are `[[heat_sources]]`,
    diffusion constants are per material)."""

    ambient_temperature: Float = Field(293.15, gt=0, le=1e5, description="Ambient air "
                                                                            "temperature (K).")
    surface_cooling: Float = Field(
        0.0, ge=0, le=1e4, description="Rate at which the free surface relaxes to the "
                                       "ambient temperature (1/s); 0: no ambient cooling.")
    cooling_schedule: Schedule | None = Field(
        None, json_schema_extra={"default_text": "always on"}, description="On intervals of the ambient cooling (s); default: always on.")


class Scene(_Strict):
    """A whole scene file."""

    name: str = Field(min_length=1, description="Scene name, shown by `sphpipe info`.")
    description: str = Field("", description="Free text.")
    simulation: Simulation
    container: Container
    materials: dict[str, Material] = Field(min_length=1, description="Materials by name.")
    objects: list[SceneObject] = Field(min_length=1, description="Objects, sampled in order.")
    heat: HeatSettings = Field(default_factory=HeatSettings, description="Ambient cooling.")
    heat_sources: list[HeatSource] = Field([], description="Heated or cooled boxes.")
    emitters: list[Emitter] = Field([], description="Nozzles pouring liquid over time.")
    render: Render = Field(default_factory=Render, description="Image settings.")


SECTIONS = [Scene, Simulation, Container, Material, BoxObject, SphereObject, CylinderObject,
            MeshObject, Emitter, HeatSettings, HeatSource, Render]
