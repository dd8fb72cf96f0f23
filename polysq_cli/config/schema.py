"""Case-file schema (pydantic v2). SI units throughout: m, kg, s, Pa; angles in degrees.

Each field's ``description`` is one sentence of meaning ending with its unit in brackets (``[m]``,
``[-]`` for dimensionless); ``config.reference`` builds docs/reference/config.md and the JSON
Schema for editors from it, and the loader appends it to error messages.

Every model forbids unknown keys. Ranges are physical sanity bounds chosen to catch unit slips
(a diameter of 5 is 5 m, not 5 mm); ``config.checks`` adds the cross-field rules (orifice inside the
box, referenced materials exist, the bed fits the container) with the YAML path of the culprit.
Defaults for materials are the paper's Table 3.
"""

from __future__ import annotations

from typing import Annotated, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from polysq_cli.shapes.presets import PRESET_NAMES

PresetName = Literal[PRESET_NAMES]  # type: ignore[valid-type]


class Strict(BaseModel):
    """Base of every case model: unknown keys are errors and types are strict (``count: yes`` is
    not 1). Case data is validated in pydantic's JSON mode (``config.load``), where a YAML list is
    a valid tuple and an integer a valid float, but a boolean or a string is never a number."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True, strict=True)


# Sanity bounds in SI units; out-of-range values are almost always unit slips.
Length = Annotated[float, Field(gt=0.0, le=100.0, allow_inf_nan=False)]
SmallLength = Annotated[float, Field(gt=0.0, le=1.0, allow_inf_nan=False)]
Duration = Annotated[float, Field(gt=0.0, le=1e6, allow_inf_nan=False)]
Blockiness = Annotated[float, Field(ge=2.0, le=20.0, allow_inf_nan=False)]
Fraction = Annotated[float, Field(gt=0.0, le=1.0, allow_inf_nan=False)]
Accel = Annotated[float, Field(ge=-1e4, le=1e4, allow_inf_nan=False)]
# Shape semi-axes are proportions: the species' d_eq sets the size exactly.
Proportion = Annotated[float, Field(gt=0.0, le=1e6, allow_inf_nan=False)]


class Material(Strict):
    """Particle or wall material. Defaults: paper Table 3."""

    density: float = Field(2500.0, ge=1.0, le=1e5, description="Density of the solid [kg/m^3]")
    youngs_modulus: float = Field(5e8, ge=1e3, le=1e13, description="Young's modulus E [Pa]")
    poisson_ratio: float = Field(0.25, gt=-1.0, lt=0.5, description="Poisson's ratio nu [-]")
    sliding_friction: float = Field(
        0.3, ge=0.0, le=10.0,
        description="Coulomb sliding friction coefficient mu_s: the tangential force is capped "
                    "at mu_s times the normal force [-]")
    rolling_friction: float = Field(
        0.0, ge=0.0, le=1.0,
        description="Rolling friction coefficient mu_r of paper Table 1; the paper gives no "
                    "value, so it is off by default [-]")
    restitution: float | None = Field(
        None, gt=0.0, le=1.0,
        description="Normal coefficient of restitution e; the normal damping is computed from it "
                    "exactly (PHYSICS.md §7); give either this or normal_damping [-]")
    normal_damping: float | None = Field(
        None, ge=0.0, le=2.0,
        description="Raw normal damping coefficient C_n of paper Table 1, the paper's way; 0.3 "
                    "(paper Table 3) when neither it nor restitution is given [-]")
    tangential_damping: float = Field(0.3, ge=0.0, le=2.0,
                                      description="Tangential damping coefficient C_t of paper "
                                                  "Table 1 [-]")

    @model_validator(mode="after")
    def _one_damping(self):
        if self.restitution is not None and self.normal_damping is not None:
            raise ValueError("give either restitution or normal_damping, not both")
        if self.restitution is None and self.normal_damping is None:
            object.__setattr__(self, "normal_damping", 0.3)
        return self


class MaterialPair(Strict):
    """Override of the contact parameters between two materials (for particle-wall pairs, name
    the wall material)."""

    materials: tuple[str, str] = Field(
        description="The two material names (either order; the same name twice for contacts "
                    "within one material)")
    sliding_friction: float | None = Field(
        None, ge=0.0, le=10.0,
        description="Sliding friction mu_s of the pair; default: the mean of the two [-]")
    rolling_friction: float | None = Field(
        None, ge=0.0, le=1.0,
        description="Rolling friction mu_r of the pair; default: the mean of the two [-]")
    restitution: float | None = Field(
        None, gt=0.0, le=1.0,
        description="Restitution e of the pair; default: the mean of the two materials' normal "
                    "damping [-]")
    normal_damping: float | None = Field(
        None, ge=0.0, le=2.0, description="Raw normal damping C_n of the pair [-]")
    tangential_damping: float | None = Field(
        None, ge=0.0, le=2.0,
        description="Tangential damping C_t of the pair; default: the mean of the two [-]")

    @model_validator(mode="after")
    def _one_damping(self):
        if self.restitution is not None and self.normal_damping is not None:
            raise ValueError("give either restitution or normal_damping, not both")
        return self


class Contact(Strict):
    """Choices of the contact law beyond the materials' parameters."""

    rolling_model: Literal["constant_torque", "elastic_plastic"] = Field(
        "constant_torque",
        description="How rolling friction acts. constant_torque: paper Table 1, mu_r R |F_n| "
                    "against the relative rotation (LIGGGHTS cdt); for a body at rest it flips "
                    "sign every step, so a pile with rolling friction creeps slowly. "
                    "elastic_plastic: a rolling spring of stiffness k_t R*^2 capped at the same "
                    "torque (LIGGGHTS epsd2), equal to the constant torque while rolling and "
                    "able to hold a pile at rest")


class ShapeSpec(Strict):
    """Particle shape: a preset, symmetric semi-axes, or the six poly-superquadric semi-axes.

    Give exactly one of preset, semi_axes, or rx + ry + rz; optionally with n1 and n2 (default 2,
    or the preset's), or with blockiness. Semi-axes here are proportions: the species' d_eq sets
    the size exactly.
    """

    preset: PresetName | None = Field(
        None, description="Name of a preset shape of the paper (see the shape presets)")
    semi_axes: tuple[Proportion, Proportion, Proportion] | None = Field(
        None, description="Semi-axes a : b : c along x, y, z of a symmetric superquadric, as "
                          "proportions [-]")
    rx: tuple[Proportion, Proportion] | None = Field(
        None, description="Semi-axes rx+ : rx- along +x and -x of a poly-superquadric, as "
                          "proportions [-]")
    ry: tuple[Proportion, Proportion] | None = Field(
        None, description="Semi-axes ry+ : ry- along +y and -y, as proportions [-]")
    rz: tuple[Proportion, Proportion] | None = Field(
        None, description="Semi-axes rz+ : rz- along +z and -z, as proportions [-]")
    n1: Blockiness | None = Field(
        None, description="Blockiness of the profile along z: 2 is round, larger is boxier [-]")
    n2: Blockiness | None = Field(
        None, description="Blockiness of the x-y cross-section: 2 is round, larger is boxier [-]")
    blockiness: Blockiness | None = Field(None, description="Sets n1 = n2 [-]")

    @model_validator(mode="after")
    def _one_form(self):
        axes = [self.rx, self.ry, self.rz]
        forms = sum([self.preset is not None, self.semi_axes is not None,
                     any(a is not None for a in axes)])
        if forms != 1:
            raise ValueError("give exactly one of: preset, semi_axes, or rx + ry + rz")
        if any(a is not None for a in axes) and not all(a is not None for a in axes):
            raise ValueError("a poly-superquadric needs all three of rx, ry, rz as [plus, minus]")
        if self.blockiness is not None and (self.n1 is not None or self.n2 is not None):
            raise ValueError("give either blockiness (sets n1 = n2) or n1/n2, not both")
        return self


class Species(Strict):
    """One kind of particle: a shape, a size and a count, all of one material."""

    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_.-]+$",
                      description="Species name, used in tables and logs")
    shape: ShapeSpec = Field(description="Shape of the particles; d_eq sets their size")
    d_eq: SmallLength = Field(description="Volume-equivalent diameter: the diameter of the sphere "
                                          "of the same volume [m]")
    count: int = Field(gt=0, le=10_000_000, description="Number of particles [-]")
    material: str | None = Field(None, description="Name of the particles' material in "
                                                   "materials; may be left out when there is "
                                                   "only one")


class Container(Strict):
    """Vertical box of the packing stage: x in [-L/2, L/2], y in [-W/2, W/2], z in [0, H]."""

    length: Length = Field(0.075, description="Inner length L0 along x [m]")
    width: Length = Field(0.075, description="Inner width W0 along y [m]")
    height: Length = Field(0.180, description="Height H of the vertical walls above the hopper "
                                              "[m]")


class Hopper(Strict):
    """Converging bottom under the container (paper Fig. 10): four walls at the base angle to the
    horizontal, down to a centred rectangular orifice. base_angle_deg = 0 is a flat-bottomed silo."""

    base_angle_deg: float = Field(30.0, ge=0.0, le=85.0,
                                  description="Angle theta of the hopper walls to the "
                                              "horizontal; 0 is a flat-bottomed silo [deg]")
    orifice_length: Length = Field(0.025, description="Length L1 of the orifice along x [m]")
    orifice_width: Length = Field(0.025, description="Width W1 of the orifice along y [m]")


class Gate(Strict):
    """A wall closing the orifice during packing; the discharge stage removes it."""

    enabled: bool = Field(True, description="Whether the gate closes the orifice while the bed "
                                            "is packed")


class Geometry(Strict):
    """The walls: a vertical container, the hopper under it and the gate over its orifice."""

    container: Container = Field(Container(), description="The box the bed is packed in")
    hopper: Hopper | None = Field(Hopper(), description="The converging bottom with the "
                                                        "orifice; null for a closed flat floor")
    gate: Gate = Field(Gate(), description="The wall over the orifice during packing")
    wall_material: str | None = Field(None, description="Name of the material of every wall in "
                                                        "materials; may be left out when there "
                                                        "is only one")


class TimeStep(Strict):
    """Either an explicit step or a fraction of the Rayleigh step of the smallest particle: give
    exactly one of dt or rayleigh_fraction."""

    dt: float | None = Field(None, gt=0.0, le=1e-2, description="Explicit time step [s]")
    rayleigh_fraction: float | None = Field(
        None, gt=0.0, le=1.0,
        description="Time step as a fraction of the Rayleigh step of the smallest species "
                    "(0.1-0.2 is usual) [-]")

    @model_validator(mode="after")
    def _one_form(self):
        if (self.dt is None) == (self.rayleigh_fraction is None):
            raise ValueError("give exactly one of dt (s) or rayleigh_fraction")
        return self


class Insertion(Strict):
    """Random non-overlapping insertion (bounding spheres, as the paper does)."""

    region_bottom: Fraction = Field(0.3, description="Lower edge of the insertion region (which "
                                                     "reaches the top) as a fraction of the "
                                                     "container height [-]")
    batch_size: int = Field(500, gt=0, description="Particles inserted per batch [-]")
    interval: Duration = Field(0.02, description="Simulated time between batches [s]")
    max_attempts: int = Field(100, gt=0, description="Random tries per particle; a particle that "
                                                     "finds no room ends the batch [-]")


class PackingStop(Strict):
    """When packing ends: "settled" once every particle is inserted and the bed has stayed below
    both thresholds for settle_time, else "time limit" at max_time."""

    max_time: Duration = Field(2.0, description="Longest simulated time of the stage [s]")
    kinetic_energy_per_particle: float = Field(
        1e-9, gt=0.0, description="Settling threshold on the kinetic energy (translational and "
                                  "rotational) per particle [J]")
    max_speed: float = Field(5e-3, gt=0.0,
                             description="Settling threshold on the largest particle speed [m/s]")
    settle_time: Duration = Field(0.02, description="How long the bed must stay below both "
                                                    "thresholds [s]")


class PackingStage(Strict):
    """Insert the particles in batches above the closed gate and let them settle (paper Fig. 9)."""

    kind: Literal["packing"] = Field(description="Stage kind")
    name: str = Field("packing", description="Stage name; its folder is NN_<name>")
    insertion: Insertion = Field(Insertion(), description="How the particles are inserted")
    stop: PackingStop = Field(PackingStop(), description="When the stage ends")


class DischargeStop(Strict):
    """When discharge ends: "discharged" at the discharged fraction, "jammed" after jam_time
    without a discharged particle, or "time limit" at max_time."""

    max_time: Duration = Field(5.0, description="Longest simulated time after the gate opens [s]")
    discharged_fraction: Fraction = Field(1.0, description="Fraction of the bed mass whose "
                                                           "discharge ends the stage [-]")
    jam_time: Duration = Field(0.5, description="Time without a discharged particle that counts "
                                                "as a jam [s]")


class DischargeStage(Strict):
    """Open the gate and let the bed drain through the orifice, recording the discharged mass
    against time and its mean flow rate Q*."""

    kind: Literal["discharge"] = Field(description="Stage kind")
    name: str = Field("discharge", description="Stage name; its folder is NN_<name>")
    cut_below_orifice: Length = Field(0.02, description="Depth below the orifice at which a "
                                                        "particle's mass centre counts as "
                                                        "discharged and it is removed [m]")
    record_interval: Duration = Field(1e-3, description="Simulated time between samples of the "
                                                        "discharged mass (discharge.csv) [s]")
    flow_rate_window: tuple[Fraction, Fraction] = Field(
        (0.2, 0.8), description="Discharged-mass fractions between which Q* is fitted as the "
                                "slope of mass against time [-]")
    stop: DischargeStop = Field(DischargeStop(), description="When the stage ends")

    @field_validator("flow_rate_window")
    @classmethod
    def _window_order(cls, window):
        if not window[0] < window[1]:
            raise ValueError("the first fraction must be smaller than the second")
        return window


Stage = Annotated[Union[PackingStage, DischargeStage], Field(discriminator="kind")]


class Solver(Strict):
    """Numerical settings of the contact search (the defaults are the tested ones; see
    benchmarks/RESULTS.md for what they cost and buy)."""

    newton_tolerance: float = Field(
        1e-8, gt=0.0, le=1e-3, allow_inf_nan=False,
        description="Convergence tolerance of the midway-point Newton solve, relative to the "
                    "body size [-]")
    newton_max_iterations: int = Field(50, ge=5, le=1000,
                                       description="Iteration cap of one Newton solve [-]")
    skin: float = Field(0.1, gt=0.0, le=2.0, allow_inf_nan=False,
                        description="Verlet skin as a fraction of the smallest bounding radius; "
                                    "the neighbour list is rebuilt when a body moves skin / 2 "
                                    "[-]")


class Guard(Strict):
    """Instability guard: stops a run whose state has gone unphysical, with a one-line diagnosis,
    a diagnostic checkpoint (guard.h5) and exit code 3. Not part of the stage hashes."""

    enabled: bool = Field(True, description="Check the state while the stages run")
    check_interval: Duration = Field(
        1e-3, description="Simulated time between checks of non-finite values, speeds, "
                          "positions and energy (overlaps are checked every step) [s]")
    max_overlap: float = Field(
        0.1, gt=0.0, le=1.0, allow_inf_nan=False,
        description="Largest allowed overlap as a fraction of the smaller body's "
                    "volume-equivalent diameter d_eq [-]")
    max_speed: float | None = Field(
        None, gt=0.0, allow_inf_nan=False,
        description="Largest allowed particle speed; default: 3 x (the free-fall speed over the "
                    "height of the walls + the fastest wall speed), at least 1 m/s [m/s]")
    domain_margin: float = Field(
        2.0, ge=0.0, le=100.0, allow_inf_nan=False,
        description="How far (in largest bounding radii) a mass centre may lie outside the "
                    "wall meshes' bounding box (sides and bottom; the top is open) before the "
                    "particle counts as escaped; behind an infinite plane wall the limit is one "
                    "bounding radius [-]")
    max_energy_gain: float = Field(
        0.1, gt=0.0, allow_inf_nan=False,
        description="Largest allowed rise of the kinetic + gravitational energy of the active "
                    "particles above its lowest value in the stage, as a fraction of their "
                    "weight x volume-equivalent diameter, M g d_eq (checked every "
                    "check_interval over the particles active at both checks; contact spring "
                    "energy is not counted, so its release between two checks counts as a rise: "
                    "up to 0.04 in beds of restitution 1; off without gravity or with moving "
                    "walls) [-]")
    max_time_step_ratio: float = Field(
        1.0, gt=0.0, allow_inf_nan=False,
        description="Largest allowed time step as a multiple of the Rayleigh step of the "
                    "smallest species; a larger one stops the run at its first check (every bed "
                    "of the stress matrix is stable up to 1, and at 1.5 a dissipative bed of "
                    "cubes gains energy: benchmarks/RESULTS.md) [-]")
    min_contact_steps: float = Field(
        3.0, ge=0.0, allow_inf_nan=False,
        description="Fewest time steps a Hertz contact may last at the speed of the fastest "
                    "particle (a head-on contact with its own kind, checked every "
                    "check_interval): below it the step cannot resolve the collision (velocity "
                    "Verlet is unstable below about 1.6 steps per contact and makes energy in "
                    "each one well before that); 0 switches the check off [-]")


class Output(Strict):
    """Where a run writes and how often (intervals in simulated time)."""

    directory: str = Field("runs", description="Parent folder of the run folder "
                                               "<name>-<hash8>, relative to the working "
                                               "directory")
    frame_interval: Duration = Field(0.01, description="Time between trajectory frames [s]")
    series_interval: Duration = Field(1e-3, description="Time between rows of series.csv [s]")
    checkpoint_interval: Duration = Field(0.05, description="Time between checkpoints [s]")


class Case(Strict):
    """A complete simulation case."""

    name: str = Field(min_length=1, max_length=80, pattern=r"^[A-Za-z0-9_.-]+$",
                      description="Case name; the run folder is <name>-<hash8>")
    description: str = Field("", description="Free text about the case")
    seed: int = Field(0, ge=0, lt=2**63, description="Seed of the random insertion (positions "
                                                     "and orientations) [-]")
    gravity: tuple[Accel, Accel, Accel] = Field((0.0, 0.0, -9.81),
                                                description="Gravitational acceleration (x, y, "
                                                            "z) [m/s^2]")
    materials: dict[Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]+$")], Material] = Field(
        min_length=1, description="Materials by name; species and walls refer to these names")
    material_pairs: list[MaterialPair] = Field(
        [], description="Contact parameters for given pairs of materials, overriding the means "
                        "of the two")
    contact: Contact = Field(Contact(), description="Choices of the contact law (rolling "
                                                    "friction model)")
    species: list[Species] = Field(min_length=1, description="The kinds of particle in the bed")
    geometry: Geometry = Field(Geometry(), description="Container, hopper and gate")
    time_step: TimeStep = Field(TimeStep(rayleigh_fraction=0.15),
                                description="The time step, explicit or from the Rayleigh step")
    stages: list[Stage] = Field(min_length=1, description="Stages run in order, each chosen by "
                                                          "its kind: packing, then discharge")
    solver: Solver = Field(Solver(), description="Numerical settings of the contact search")
    guard: Guard = Field(Guard(), description="Checks that stop a run whose state has gone "
                                              "unphysical")
    output: Output = Field(Output(), description="Output folder and intervals")


# -- sweep files ---------------------------------------------------------------------------------
#: A dotted path into a case file: ``geometry.hopper.base_angle_deg``, ``species.0.shape`` (or
#: ``species[0].shape``); integers index lists.
DottedPath = Annotated[str, Field(pattern=r"^[A-Za-z_][A-Za-z0-9_]*((\.[A-Za-z_][A-Za-z0-9_]*)"
                                          r"|(\.[0-9]+)|(\[[0-9]+\]))*$")]
CaseName = Annotated[str, Field(min_length=1, max_length=80, pattern=r"^[A-Za-z0-9_.-]+$")]


class SweepCase(Strict):
    """One extra case of a sweep, beside the grid: the base case with these overrides."""

    name: CaseName | None = Field(None, description="Case name; default <sweep name>-NNN, its "
                                                    "number in the sweep")
    set: dict[DottedPath, object] = Field(description="Overrides by dotted path, e.g. "
                                                      "geometry.hopper.base_angle_deg: 45")


class SweepOutput(Strict):
    """Where a sweep writes."""

    directory: str = Field("runs/sweeps", description="Parent folder of sweep folders, relative "
                                                      "to the working directory; the sweep's "
                                                      "run folders go in <directory>/<name>/")


class Sweep(Strict):
    """A parameter study: a base case, overrides for every case, a grid expanded to its
    Cartesian product (first key varies slowest) and an optional list of extra cases."""

    name: CaseName = Field(description="Sweep name; its runs go in <output.directory>/<name>/")
    description: str = Field("", description="Free text about the sweep")
    base: str = Field(min_length=1, description="Base case file, relative to the sweep file")
    set: dict[DottedPath, object] = Field(
        {}, description="Overrides by dotted path applied to every case before the grid's (e.g. "
                        "a smaller count)")
    grid: dict[DottedPath, Annotated[list[object], Field(min_length=1)]] = Field(
        {}, description="Values per dotted path; every combination is a case, the first key "
                        "varying slowest")
    cases: list[SweepCase] = Field([], description="Extra cases, run after the grid's")
    output: SweepOutput = Field(SweepOutput(), description="Where the sweep's runs go")

    @model_validator(mode="after")
    def _some_cases(self):
        if not self.grid and not self.cases:
            raise ValueError("a sweep needs a grid (dotted path: [values]) or a list of cases")
        return self
