"""The sweep file ``SWEEP.toml``: parsing and validation (thesis §5).

All the field checks of the sweep stage live in this one module (the project's field-validator
style: every error is one CoasterError naming the file and the dotted field), so that they
can move onto the shared validator (coaster_mj/params.py) later without touching the rest.

Layout::

    [sweep]
    name = "spinner operating cases"
    track = "../../tracks/spinner"        # paths relative to the sweep file
    vehicle = "../spinning_car.toml"
    design = "lhs"                        # "factorial" | "lhs" (Latin hypercube)
    samples = 200                         # lhs: number of cases
    seed = 1                              # lhs: the generator's seed
    sample_dt = 0.25                      # s, load sampling (thesis §3.1)

    [factors]
    occupancy = ["1111", "1100"]          # 4-char seat strings, or "all" (the 2^4 - 1 occupied ones);
                                          # a train (vehicle = a train file): "1111-1100-0000-1000"
    passenger_mass = { min = 40, max = 110, levels = 3 }
    rolling_friction = [0.7, 1.0, 1.5]
    head_wind = { distribution = "normal", mean = 0, std = 5, min = -15, max = 15 }

A factor is a fixed number, a list of values, a range ``{min, max}`` (``levels`` for the full
factorial; uniform in the Latin hypercube) or a distribution (``uniform`` or ``normal``,
Latin hypercube only). Factors not given keep the base model's value.

Trains (``vehicle`` a train file, vehicle/train.py): an occupancy is one
4-character group per car joined by ``-`` (car 1 = the lead car), checked against the train's
number of cars. ``"all"`` for a train of N > 1 cars samples every car's pattern independently
from the 15 occupied single-car patterns: one Latin-hypercube dimension per car (design.py),
so each car sees every pattern about equally often; the full factorial of "all" would be
15^N cases (50 625 for 4 cars) and is refused: give design = "lhs" or list the train patterns.
The passenger-mass factors (``passenger_mass``, ``mass_seatK``) apply to the same seat of every
car of the train (a seat-mass factor per car and seat is not offered: 4 N dimensions).

A single car on compliant wheels (``vehicle`` with ``[vehicle] contact = "compliant"``) also
takes :data:`CONTACT_FACTORS`: ``wheel_stiffness_scale``, ``play_vertical`` and ``play_lateral``
(mm) set the vehicle's ``[contact]`` fields of the same names (every wheel set's play), within
the vehicle file's ranges; ``irregularity_scale`` multiplies every amplitude of the irregularity
file the vehicle names, each scaled amplitude within that file's range. On a rigid car or a train
they are refused: the rail rows would ignore them.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path

from coaster_mj.accel.limits import DEFAULT_LIMITS, load_limits
from coaster_mj.errors import CoasterError
from coaster_mj.io.toml import read_toml
from coaster_mj.params import RANGES, check_option, finite_number
from coaster_mj.sim.validate import check_ride_inputs
from coaster_mj.track.irregularity import load_irregularity, scaled_beyond
from coaster_mj.vehicle.definition import load_vehicle
from coaster_mj.vehicle.train import is_train_file, load_train

SEATS = 4
WHEEL_TYPES = ("running", "guide", "upstop")

# a passenger's mass: the vehicle file's range of [passenger] mass (coaster_mj.params.RANGES)
_PASSENGER = RANGES["vehicle"]["passenger.mass"]
# the compliant wheels' fields of the vehicle file's [contact] table, with their ranges
_STIFFNESS = RANGES["vehicle"]["contact.stiffness_scale"]
_PLAY_V = RANGES["vehicle"]["contact.play_vertical"]
_PLAY_L = RANGES["vehicle"]["contact.play_lateral"]
# the irregularity amplitude factor: up to 10 x the file's class (the shipped class x 10 is the
# railway low-disturbance spectrum x 5 and 10 mm steps at the joints, beyond any accepted track)
IRREGULARITY_SCALE_MAX = 10.0

#: factor name -> (unit, what it does, lower bound, upper bound) of admissible values. Listed
#: values, ranges and distributions are held to these bounds; a normal distribution is clipped
#: to them (to its own min/max where given). Friction multipliers: 0 (none) .. 10 times the
#: model; wind: up to 60 m/s (hurricane force, far beyond the operating limit of any ride);
#: a chain or brake of 0 is a stopped chain / failed brake, a case the sweep may study.
FACTORS: dict[str, tuple[str, str, float, float]] = {
    "passenger_mass": ("kg", "mass of every seated passenger", _PASSENGER.lo, _PASSENGER.hi),
    **{f"mass_seat{k}": ("kg", f"mass of the passenger in seat {k}", _PASSENGER.lo, _PASSENGER.hi)
       for k in range(1, SEATS + 1)},
    "rolling_friction": ("-", "multiplier on the rolling resistance of every wheel", 0.0, 10.0),
    **{f"rolling_friction_{t}": ("-", f"multiplier on the rolling resistance of the {t} wheels", 0.0, 10.0)
       for t in WHEEL_TYPES},
    "bearing_friction": ("-", "multiplier on every bearing moment (wheels and pivot)", 0.0, 10.0),
    **{f"bearing_friction_{t}": ("-", f"multiplier on the bearing moment of the {t} wheels", 0.0, 10.0)
       for t in (*WHEEL_TYPES, "pivot")},
    "wind_x": ("m/s", "uniform wind, world x component (air velocity)", -60.0, 60.0),
    "wind_y": ("m/s", "uniform wind, world y component", -60.0, 60.0),
    "wind_z": ("m/s", "uniform wind, world z component", -60.0, 60.0),
    "head_wind": ("m/s", "wind along the track against the travel (negative: tail wind)", -60.0, 60.0),
    "chain_speed": ("m/s", "chain speed of every lift section", 0.0, RANGES["sections"]["section.chain_speed"].hi),
    "brake_decel": ("m/s^2", "deceleration of every brake section", 0.0, 20.0),
    "release_angle": ("rad", "gondola angle held on the lift, the angle at release", -20.0, 20.0),
    # the compliant wheels and the irregular rails (vehicle.contact = "compliant"): the names and
    # ranges of the vehicle file's [contact] fields (coaster_mj.params.RANGES); the irregularity
    # as a factor on the amplitudes of the irregularity file the vehicle names
    "wheel_stiffness_scale": ("-", "the vehicle's contact.stiffness_scale: factor on every tyre's Hertz constant "
                              "(< 1 worn or softer tyres, > 1 hardened)", _STIFFNESS.lo, _STIFFNESS.hi),
    "play_vertical": ("mm", "the vehicle's contact.play_vertical of every wheel set: running to up-stop wheel "
                      "clearance around the tube", _PLAY_V.lo, _PLAY_V.hi),
    "play_lateral": ("mm", "the vehicle's contact.play_lateral of every wheel set: total clearance of an axle "
                     "station's guide wheels", _PLAY_L.lo, _PLAY_L.hi),
    "irregularity_scale": ("-", "factor on every amplitude of the vehicle's contact.irregularity (spectrum scale, "
                           "joint step and kink): 0 design rails, 1 the file's class", 0.0, IRREGULARITY_SCALE_MAX),
}
#: the factors that need a vehicle on compliant wheels (vehicle.contact = "compliant")
CONTACT_FACTORS = ("wheel_stiffness_scale", "play_vertical", "play_lateral", "irregularity_scale")
SWEEP_KEYS = {"name", "track", "vehicle", "models", "limits", "design", "samples", "seed", "sample_dt",
              "dt_out", "t_end", "timestep"}
DISTRIBUTIONS = ("uniform", "normal")


@dataclass(frozen=True)
class Factor:
    """One factor: listed ``values``, or a range/distribution sampled by the design."""

    name: str
    values: tuple = ()               # listed (or levels of a range, factorial)
    low: float | None = None         # range / clip bounds
    high: float | None = None
    distribution: str | None = None  # "uniform" | "normal" (lhs)
    mean: float | None = None
    std: float | None = None
    per_car: int = 0                 # occupancy "all" of a train: N cars sampled independently (lhs)

    @property
    def listed(self) -> bool:
        return bool(self.values)


@dataclass(frozen=True)
class SweepSpec:
    path: Path
    name: str
    track: Path
    vehicle: Path
    models: Path | None
    limits: Path | None
    design: str
    samples: int | None
    seed: int
    sample_dt: float
    dt_out: float
    t_end: float | None
    timestep: float | None
    factors: tuple[Factor, ...] = field(default_factory=tuple)
    n_cars: int = 1                  # cars of the train (1: a single car or a train of one car)
    is_train: bool = False           # the vehicle is a train file (vehicle/train.py)

    def factor_names(self) -> list[str]:
        return [f.name for f in self.factors]


def _fail(path: Path, where: str, what: str):
    raise CoasterError(f"{path}: {where}: {what}")


def _number(path: Path, where: str, v, lo: float | None = None, hi: float | None = None,
            positive: bool = False) -> float:
    if not finite_number(v):
        _fail(path, where, f"must be a finite number, got {v!r}")
    v = float(v)
    if positive and v <= 0.0:
        _fail(path, where, f"must be > 0, got {v:g}")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        _fail(path, where, f"{v:g} is outside [{lo:g}, {hi:g}]")
    return v


def _integer(path: Path, where: str, v, lo: int = 0) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        _fail(path, where, f"must be an integer >= {lo}, got {v!r}")
    return int(v)


def _path(base: Path, path: Path, where: str, v, must_exist: bool = True) -> Path:
    if not isinstance(v, str) or not v:
        _fail(path, where, f"must be a path string, got {v!r}")
    p = Path(v)
    p = p if p.is_absolute() else (base / p)
    if must_exist and not p.exists():
        _fail(path, where, f"{p} does not exist")
    return p.resolve()


def occupancy_patterns(path: Path, v, n_cars: int = 1, design: str = "factorial") -> tuple[tuple[str, ...], int]:
    """Seat strings like ``1100`` (seat k occupied where character k is 1); ``"all"``: every
    pattern with at least one passenger (2^4 - 1). A train of ``n_cars`` > 1: one group per car
    joined by ``-``; its ``"all"`` is the 15 single-car patterns sampled per car (returned with
    ``per_car`` = n_cars; the Latin hypercube only). Returns (patterns, per_car)."""
    where = "factors.occupancy"
    single = tuple("".join(b) for b in itertools.product("10", repeat=SEATS) if "1" in b)
    if v == "all":
        if n_cars == 1:
            return single, 0
        if design != "lhs":
            _fail(path, where, f'"all" for a train of {n_cars} cars is 15^{n_cars} = {15 ** n_cars} cases in a full '
                  'factorial: use design = "lhs" (each car\'s pattern sampled independently) or list the train '
                  'patterns (e.g. ["1111-1111", "1100-0011"])')
        return single, n_cars
    items = [v] if isinstance(v, str) else v
    example = "-".join(["1100"] * n_cars)
    if not isinstance(items, list) or not items:
        if n_cars == 1:
            _fail(path, where, 'must be "all" or a list of 4-character seat strings like "1100"')
        _fail(path, where, f'must be "all" or a list of train seat strings like "{example}" (one group per car)')
    out = []
    for i, x in enumerate(items):
        groups = x.split("-") if isinstance(x, str) else None
        if n_cars == 1 and (not isinstance(x, str) or len(x) != SEATS or set(x) - {"0", "1"}) and "-" not in str(x):
            _fail(path, f"{where}[{i}]", f"{x!r} is not a {SEATS}-character string of 0 and 1 (e.g. \"1100\")")
        if groups is None or any(len(g) != SEATS or set(g) - {"0", "1"} for g in groups):
            _fail(path, f"{where}[{i}]", f"{x!r} is not a {SEATS}-character string of 0 and 1 per car, cars joined "
                  f"by '-' (e.g. \"{example}\")")
        if len(groups) != n_cars:
            what = f"the train has {n_cars} cars" if n_cars > 1 else "the vehicle is a single car"
            _fail(path, f"{where}[{i}]", f"{x!r} has {len(groups)} car group(s), {what} (e.g. \"{example}\")")
        if "1" not in x:
            _fail(path, f"{where}[{i}]", f"{x!r} seats no passenger: the ride's EN 13814 assessment and loads are "
                  "those of the passengers (at least one seat 1)")
        out.append(x)
    if len(set(out)) != len(out):
        _fail(path, where, "lists a pattern twice")
    return tuple(out), 0


def parse_factor(path: Path, name: str, v, design: str, n_cars: int = 1) -> Factor:
    """One [factors] entry (see the module docstring); ``n_cars``: the train's cars (occupancy)."""
    where = f"factors.{name}"
    if name == "occupancy":
        values, per_car = occupancy_patterns(path, v, n_cars, design)
        return Factor(name, values, per_car=per_car)
    if name not in FACTORS:
        _fail(path, where, f"unknown factor (known: occupancy, {', '.join(FACTORS)})")
    _, _, lo, hi = FACTORS[name]
    if isinstance(v, int | float) and not isinstance(v, bool):
        return Factor(name, (_number(path, where, v, lo, hi),))
    if isinstance(v, list):
        if not v:
            _fail(path, where, "an empty list")
        return Factor(name, tuple(_number(path, f"{where}[{i}]", x, lo, hi) for i, x in enumerate(v)))
    if not isinstance(v, dict):
        _fail(path, where, f"must be a number, a list, or a table {{min, max[, levels]}} / {{distribution, ...}}, got {v!r}")
    unknown = set(v) - {"min", "max", "levels", "distribution", "mean", "std", "values"}
    if unknown:
        _fail(path, f"{where}.{sorted(unknown)[0]}", "unknown key (known: values, min, max, levels, distribution, "
              "mean, std)")
    if "values" in v:
        return parse_factor(path, name, v["values"], design, n_cars)
    dist = v.get("distribution", "uniform")
    if dist not in DISTRIBUTIONS:
        _fail(path, f"{where}.distribution", f"{dist!r} is not one of {', '.join(DISTRIBUTIONS)}")
    low = _number(path, f"{where}.min", v["min"], lo, hi) if "min" in v else None
    high = _number(path, f"{where}.max", v["max"], lo, hi) if "max" in v else None
    if dist == "uniform":
        if low is None or high is None:
            _fail(path, where, "a range needs both min and max")
        if high <= low:
            _fail(path, f"{where}.max", f"must be > min ({low:g}), got {high:g}")
        if design == "factorial":
            if "levels" not in v:
                _fail(path, f"{where}.levels", "the full factorial needs the number of levels of a range")
            n = _integer(path, f"{where}.levels", v["levels"], lo=2)
            return Factor(name, tuple(low + (high - low) * i / (n - 1) for i in range(n)), low, high)
        return Factor(name, (), low, high, "uniform")
    if design == "factorial":
        _fail(path, f"{where}.distribution", "a distribution needs design = \"lhs\" (the full factorial takes "
              "listed values or ranges with levels)")
    for key in ("mean", "std"):
        if key not in v:
            _fail(path, f"{where}.{key}", "a normal distribution needs mean and std")
    mean = _number(path, f"{where}.mean", v["mean"], lo, hi)
    std = _number(path, f"{where}.std", v["std"], positive=True)
    if low is not None and high is not None and high <= low:
        _fail(path, f"{where}.max", f"must be > min ({low:g}), got {high:g}")
    # clipped to its own min/max, else to the factor's bounds (design.py): a normal's tails
    # never reach a negative friction multiplier or a passenger outside the vehicle's range
    return Factor(name, (), lo if low is None else low, hi if high is None else high, "normal", mean, std)


def load_sweep(path: str | Path, check_inputs: bool = True) -> SweepSpec:
    """Read and check a sweep file; every error names the field. ``check_inputs``: also the
    files its cases read and the rules across them (:func:`check_case_inputs`); False where
    only the sweep's own fields and paths are needed (a stage key hashes the files, whatever
    they hold)."""
    path = Path(path).resolve()
    raw = read_toml(path, "sweep file")
    base = path.parent
    unknown = set(raw) - {"sweep", "factors"}
    if unknown:
        _fail(path, sorted(unknown)[0], "unknown table (known: [sweep], [factors])")
    sw = raw.get("sweep")
    if not isinstance(sw, dict):
        _fail(path, "sweep", "missing table [sweep]")
    bad = set(sw) - SWEEP_KEYS
    if bad:
        _fail(path, f"sweep.{sorted(bad)[0]}", f"unknown key (known: {', '.join(sorted(SWEEP_KEYS))})")
    for key in ("track", "vehicle"):
        if key not in sw:
            _fail(path, f"sweep.{key}", "missing")
    design = sw.get("design", "factorial")
    if design not in ("factorial", "lhs"):
        _fail(path, "sweep.design", f"{design!r} is not \"factorial\" or \"lhs\"")
    samples = None
    if design == "lhs":
        if "samples" not in sw:
            _fail(path, "sweep.samples", "the Latin hypercube needs the number of cases")
        samples = _integer(path, "sweep.samples", sw["samples"], lo=1)
        _in_range(path, "sweep.samples", samples)
    elif "samples" in sw:
        _fail(path, "sweep.samples", "only for design = \"lhs\" (the factorial's size is the product of the levels)")
    name = sw.get("name", path.stem)
    if not isinstance(name, str):
        _fail(path, "sweep.name", "must be a string")
    opt = {k: (_number(path, f"sweep.{k}", sw[k], positive=True) if k in sw else None)
           for k in ("sample_dt", "dt_out", "t_end", "timestep")}
    for k, val in opt.items():        # the ranges of the same settings of a ride (RANGES["options"])
        check_option(k, val, f"{path}: sweep.{k}")
    if (opt["sample_dt"] or 0.25) < (opt["dt_out"] or 0.01):
        _fail(path, "sweep.sample_dt", f"{opt['sample_dt'] or 0.25:g} s is shorter than the recording interval "
              f"sweep.dt_out = {opt['dt_out'] or 0.01:g} s the loads are sampled from")
    facs = raw.get("factors", {})
    if not isinstance(facs, dict):
        _fail(path, "factors", "must be a table")
    if not facs:
        _fail(path, "factors", "missing or empty table [factors]: a sweep varies at least one factor")
    vehicle = _path(base, path, "sweep.vehicle", sw["vehicle"])
    is_train = is_train_file(vehicle)
    n_cars = load_train(vehicle).n_cars if is_train else 1   # a train file's own errors name its field
    factors = tuple(parse_factor(path, k, v, design, n_cars) for k, v in facs.items())
    if "passenger_mass" in facs and any(k.startswith("mass_seat") for k in facs):
        _fail(path, "factors.passenger_mass", "give either passenger_mass (every seat) or mass_seatK, not both")
    if "rolling_friction" in facs and any(k.startswith("rolling_friction_") for k in facs):
        _fail(path, "factors.rolling_friction", "give either rolling_friction or rolling_friction_<type>, not both")
    if "bearing_friction" in facs and any(k.startswith("bearing_friction_") for k in facs):
        _fail(path, "factors.bearing_friction", "give either bearing_friction or bearing_friction_<type>, not both")
    _check_contact_factors(path, vehicle, is_train, [k for k in facs if k in CONTACT_FACTORS],
                           {f.name: f for f in factors})
    seed = _integer(path, "sweep.seed", sw.get("seed", 0))
    _in_range(path, "sweep.seed", seed)
    spec = SweepSpec(
        path=path, name=name,
        track=_path(base, path, "sweep.track", sw["track"]),
        vehicle=vehicle,
        models=_path(base, path, "sweep.models", sw["models"]) if "models" in sw else None,
        limits=_path(base, path, "sweep.limits", sw["limits"]) if "limits" in sw else None,
        design=design, samples=samples,
        seed=seed,
        sample_dt=opt["sample_dt"] or 0.25, dt_out=opt["dt_out"] or 0.01,
        t_end=opt["t_end"], timestep=opt["timestep"], factors=factors, n_cars=n_cars, is_train=is_train)
    if check_inputs:
        check_case_inputs(spec)
    return spec


def _check_contact_factors(path: Path, vehicle: Path, is_train: bool, names: list[str],
                           factors: dict | None = None) -> None:
    """The compliant wheels' factors need a vehicle on compliant wheels, and the irregularity's
    one the irregularity file that vehicle names (a rigid car rides the design rails on its rail
    rows: the factors would change nothing, silently), and the irregularity's largest value
    to keep every amplitude of that file within its range (``factors``: name -> Factor)."""
    if not names:
        return
    where = f"factors.{names[0]}"
    if is_train:
        _fail(path, where, f"a factor of the compliant wheels, but sweep.vehicle {vehicle} is a train "
              "(compliant wheels ride a single car: vehicle.contact = 'compliant', e.g. "
              "models/spinning_car_realistic.toml)")
    contact = load_vehicle(vehicle).contact      # the vehicle file's own errors name its field
    if contact.model != "compliant":
        _fail(path, where, f"a factor of the compliant wheels, but sweep.vehicle {vehicle} has vehicle.contact = "
              f"{contact.model!r} (use a compliant vehicle file, e.g. models/spinning_car_realistic.toml)")
    if "irregularity_scale" in names and not contact.irregularity:
        _fail(path, "factors.irregularity_scale", f"sweep.vehicle {vehicle} names no irregularity file "
              "(contact.irregularity = \"\": the design rails): there is no amplitude to scale")
    if "irregularity_scale" in names and factors is not None:
        f = factors["irregularity_scale"]
        top = max(f.values) if f.listed else f.high
        irr = vehicle.parent / contact.irregularity
        if not irr.is_file():
            _fail(path, "factors.irregularity_scale", f"the vehicle's contact.irregularity {irr} does not exist")
        beyond = scaled_beyond(load_irregularity(irr), top)      # the file's own errors name its field
        if beyond:
            _fail(path, "factors.irregularity_scale", beyond)


def _in_range(path: Path, where: str, v: int) -> None:
    rng = RANGES["sweep"][where]
    if not rng.holds(v):
        _fail(path, where, f"{v!r} is outside the range {rng.text()} ({rng.reason})")


def param_dirs(spec: SweepSpec) -> list[Path]:
    """Where the cases' ride parameter files are looked up: ``[sweep] models``, then beside the vehicle."""
    return [d for d in (spec.models, spec.vehicle.parent) if d is not None]


def limits_file(spec: SweepSpec) -> Path:
    """The EN 13814 limits of the cases: ``[sweep] limits``, else ``limits/en13814_base_case.toml``
    in the ``[sweep] models`` directory or beside the vehicle (the rule of the ride parameter
    files, and of the pipeline's accel stage), else the shipped file."""
    if spec.limits is not None:
        return spec.limits
    rel = Path("limits") / "en13814_base_case.toml"
    return next((d / rel for d in param_dirs(spec) if (d / rel).is_file()), DEFAULT_LIMITS)


def check_case_inputs(spec: SweepSpec) -> None:
    """The validation of ``simulate`` (coaster_mj.sim.validate) on the files every case reads,
    at the cases' time step, and their limits file: bad input is refused when the sweep is
    read, not as an error of each case. The factors' values are held to their bounds by
    :func:`parse_factor`."""
    check_ride_inputs(spec.vehicle, spec.track, param_dirs(spec), spec.timestep)
    load_limits(limits_file(spec))
