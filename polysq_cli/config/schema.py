"""Case-file schema (pydantic v2). SI units throughout: m, kg, s, Pa; angles in degrees.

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

    density: float = Field(2500.0, ge=1.0, le=1e5, description="kg/m^3")
    youngs_modulus: float = Field(5e8, ge=1e3, le=1e13, description="Young's modulus E, Pa")
    poisson_ratio: float = Field(0.25, gt=-1.0, lt=0.5, description="Poisson's ratio nu")
    sliding_friction: float = Field(0.3, ge=0.0, le=10.0, description="Coulomb coefficient mu_s")
    rolling_friction: float = Field(
        0.0, ge=0.0, le=1.0,
        description="rolling friction coefficient mu_r (Table 1); the paper gives no value")
    restitution: float | None = Field(
        None, gt=0.0, le=1.0,
        description="normal coefficient of restitution e; the normal damping follows exactly "
                    "(PHYSICS.md §7). Give either this or normal_damping.")
    normal_damping: float | None = Field(
        None, ge=0.0, le=2.0,
        description="raw normal damping coefficient C_n of Table 1 (paper Table 3: 0.3); "
                    "used when restitution is not given")
    tangential_damping: float = Field(0.3, ge=0.0, le=2.0,
                                      description="tangential damping coefficient C_t")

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

    materials: tuple[str, str]
    sliding_friction: float | None = Field(None, ge=0.0, le=10.0)
    rolling_friction: float | None = Field(None, ge=0.0, le=1.0)
    restitution: float | None = Field(None, gt=0.0, le=1.0)
    normal_damping: float | None = Field(None, ge=0.0, le=2.0)
    tangential_damping: float | None = Field(None, ge=0.0, le=2.0)

    @model_validator(mode="after")
    def _one_damping(self):
        if self.restitution is not None and self.normal_damping is not None:
            raise ValueError("give either restitution or normal_damping, not both")
        return self


class ShapeSpec(Strict):
    """Particle shape: a preset, symmetric semi-axes, or the six poly-superquadric semi-axes.

    Semi-axes here are proportions: the species' d_eq sets the size exactly.
    """

    preset: PresetName | None = None
    semi_axes: tuple[Proportion, Proportion, Proportion] | None = Field(
        None, description="a : b : c of a symmetric superquadric (proportions)")
    rx: tuple[Proportion, Proportion] | None = Field(None, description="rx+ : rx- (proportions)")
    ry: tuple[Proportion, Proportion] | None = Field(None, description="ry+ : ry- (proportions)")
    rz: tuple[Proportion, Proportion] | None = Field(None, description="rz+ : rz- (proportions)")
    n1: Blockiness | None = Field(None, description="blockiness of the profile along z")
    n2: Blockiness | None = Field(None, description="blockiness of the x-y cross-section")
    blockiness: Blockiness | None = Field(None, description="sets n1 = n2")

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
    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_.-]+$")
    shape: ShapeSpec
    d_eq: SmallLength = Field(description="volume-equivalent diameter, m")
    count: int = Field(gt=0, le=10_000_000)
    material: str | None = Field(None, description="name in materials; default: the only one")


class Container(Strict):
    """Vertical box of the packing stage: x in [-L/2, L/2], y in [-W/2, W/2], z in [0, H]."""

    length: Length = Field(0.075, description="L0 along x, m")
    width: Length = Field(0.075, description="W0 along y, m")
    height: Length = Field(0.180, description="H, m")


class Hopper(Strict):
    """Converging bottom under the container (paper Fig. 10): four walls at the base angle to the
    horizontal, down to a centred rectangular orifice. base_angle_deg = 0 is a flat-bottomed silo."""

    base_angle_deg: float = Field(30.0, ge=0.0, le=85.0, description="theta, degrees")
    orifice_length: Length = Field(0.025, description="L1 along x, m")
    orifice_width: Length = Field(0.025, description="W1 along y, m")


class Gate(Strict):
    """A wall closing the orifice during packing; the discharge stage removes it."""

    enabled: bool = True


class Geometry(Strict):
    container: Container = Container()
    hopper: Hopper | None = Hopper()
    gate: Gate = Gate()
    wall_material: str | None = Field(None, description="name in materials; default: the only one")


class TimeStep(Strict):
    """Either an explicit step or a fraction of the Rayleigh step of the smallest particle."""

    dt: float | None = Field(None, gt=0.0, le=1e-2, description="s")
    rayleigh_fraction: float | None = Field(None, gt=0.0, le=1.0)

    @model_validator(mode="after")
    def _one_form(self):
        if (self.dt is None) == (self.rayleigh_fraction is None):
            raise ValueError("give exactly one of dt (s) or rayleigh_fraction")
        return self


class Insertion(Strict):
    """Random non-overlapping insertion (bounding spheres, as the paper does)."""

    region_bottom: Fraction = Field(0.3, description="lower edge of the insertion region as a "
                                                     "fraction of the container height")
    batch_size: int = Field(500, gt=0, description="particles inserted per batch")
    interval: Duration = Field(0.02, description="s between batches")
    max_attempts: int = Field(100, gt=0, description="random tries per particle and batch")


class PackingStop(Strict):
    max_time: Duration = Field(2.0, description="s of simulated time")
    kinetic_energy_per_particle: float = Field(1e-9, gt=0.0, description="J")
    max_speed: float = Field(5e-3, gt=0.0, description="m/s")
    settle_time: Duration = Field(0.02, description="s the bed must stay below both thresholds")


class PackingStage(Strict):
    kind: Literal["packing"]
    name: str = "packing"
    insertion: Insertion = Insertion()
    stop: PackingStop = PackingStop()


class DischargeStop(Strict):
    max_time: Duration = Field(5.0, description="s of simulated time after the gate opens")
    discharged_fraction: Fraction = 1.0
    jam_time: Duration = Field(0.5, description="s with nothing discharged that count as a jam")


class DischargeStage(Strict):
    kind: Literal["discharge"]
    name: str = "discharge"
    cut_below_orifice: Length = Field(0.02, description="m below the orifice where particles "
                                                        "count as discharged and are removed")
    record_interval: Duration = Field(1e-3, description="s between discharged-mass samples")
    flow_rate_window: tuple[Fraction, Fraction] = Field(
        (0.2, 0.8), description="discharged-mass fractions between which Q* is fitted")
    stop: DischargeStop = DischargeStop()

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
        1e-12, gt=0.0, le=1e-3, allow_inf_nan=False,
        description="convergence tolerance of the midway-point Newton solve (dimensionless, "
                    "relative to the body size)")
    newton_max_iterations: int = Field(50, ge=5, le=1000,
                                       description="iteration cap of one Newton solve")
    skin: float = Field(0.1, gt=0.0, le=2.0, allow_inf_nan=False,
                        description="Verlet skin as a fraction of the smallest bounding radius; "
                                    "the neighbour list is rebuilt when a body moves skin / 2")


class Output(Strict):
    directory: str = Field("runs", description="parent folder of run folders")
    frame_interval: Duration = Field(0.01, description="s between trajectory frames")
    series_interval: Duration = Field(1e-3, description="s between rows of series.csv")
    checkpoint_interval: Duration = Field(0.05, description="s of simulated time between "
                                                            "checkpoints")


class Case(Strict):
    """A complete simulation case."""

    name: str = Field(min_length=1, max_length=80, pattern=r"^[A-Za-z0-9_.-]+$")
    description: str = ""
    seed: int = Field(0, ge=0, lt=2**63)
    gravity: tuple[Accel, Accel, Accel] = Field((0.0, 0.0, -9.81), description="m/s^2")
    materials: dict[Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]+$")], Material] = Field(
        min_length=1)
    material_pairs: list[MaterialPair] = []
    species: list[Species] = Field(min_length=1)
    geometry: Geometry = Geometry()
    time_step: TimeStep = TimeStep(rayleigh_fraction=0.15)
    stages: list[Stage] = Field(min_length=1)
    solver: Solver = Solver()
    output: Output = Output()


# -- sweep files ---------------------------------------------------------------------------------
#: A dotted path into a case file: ``geometry.hopper.base_angle_deg``, ``species.0.shape`` (or
#: ``species[0].shape``); integers index lists.
DottedPath = Annotated[str, Field(pattern=r"^[A-Za-z_][A-Za-z0-9_]*((\.[A-Za-z_][A-Za-z0-9_]*)"
                                          r"|(\.[0-9]+)|(\[[0-9]+\]))*$")]
CaseName = Annotated[str, Field(min_length=1, max_length=80, pattern=r"^[A-Za-z0-9_.-]+$")]


class SweepCase(Strict):
    """One extra case of a sweep, beside the grid: the base case with these overrides."""

    name: CaseName | None = Field(None, description="case name; default: <sweep name>-<number>")
    set: dict[DottedPath, object] = Field(description="overrides by dotted path, e.g. "
                                                      "geometry.hopper.base_angle_deg: 45")


class SweepOutput(Strict):
    directory: str = Field("runs/sweeps", description="parent folder of sweep folders; the "
                                                      "sweep's run folders go in <directory>/<name>/")


class Sweep(Strict):
    """A parameter study: a base case, overrides for every case, a grid expanded to its
    Cartesian product (first key varies slowest) and an optional list of extra cases."""

    name: CaseName
    description: str = ""
    base: str = Field(min_length=1, description="base case file, relative to the sweep file")
    set: dict[DottedPath, object] = Field(
        {}, description="overrides applied to every case before the grid's (e.g. a smaller count)")
    grid: dict[DottedPath, Annotated[list[object], Field(min_length=1)]] = Field(
        {}, description="values per dotted path; every combination is a case")
    cases: list[SweepCase] = Field([], description="extra cases run after the grid's")
    output: SweepOutput = SweepOutput()

    @model_validator(mode="after")
    def _some_cases(self):
        if not self.grid and not self.cases:
            raise ValueError("a sweep needs a grid (dotted path: [values]) or a list of cases")
        return self
