"""The study's configuration (config/config.yaml, merged with every ``--configfile`` and
``--config``): sweep axes, checked, expanded into cases and flights, with the per-job
resource estimates the rules declare; and the farms planned sortie by sortie.

Used by the Snakefile (``load_study(config, source, root)``) and by the tests; it needs
no Snakemake. Read with :class:`stlmission.kernel._fields.Fields`, like every other
input of stlmission: an error is one line naming the config and the field path
(``config/config.yaml + --config: fleets[1]: expected an integer >= 1, got 0``), and an
unknown key names the closest known one.

Layout (config/config.yaml is the shipped study, documented in docs/studies.md)::

    stlmission: stlmission      # the CLI: a command on PATH, or a path
    python: null                # interpreter of the helper scripts (null: Snakemake's)
    out: out/study              # relative paths: to the repository root
    missions:                   # name -> base mission and how the cases' homes are laid out
      nrel5mw: {base: missions/nrel5mw_3uav.yaml, home_spacing_m: 25, home_y_m: -45,
                home_z_m: 2, workspace_margin_m: 20}   # + optional per-mission axes
    fleets: [1, 2, 3, 4, 6]     # drones per case
    separations_m: [3, 5, 8, 12]   # Γ_dis (safety.separation_m)
    horizons_s: [600]           # deadlines T_N (horizon_s)
    margins_m: null             # ζ (robustness_threshold); null: the base mission's
    standoffs_m: null           # tasks.pylon/blades.standoff_m; null: the base mission's
    scan_speeds_mps: null       # tasks.blades.max_scan_speed_mps; null: the base mission's
    options: {allocate: [], refine: [], report: [], simulate: [], margin: []}
    flights:                    # Monte-Carlo flights of every plan: winds x seeds
      winds: {light: {gust_std_mps2: [0.05, 0.05, 0.02]}}
      seeds: [1, 2, 3]
    margin: null                # the margin study of every plan (stlmission margin)
    farms: {}                   # name -> farm file, planned sortie by sortie (rules/farm.smk)
    farm_out: out/farms         # a farm's artefacts: <farm_out>/<name>/
    farm_threads: 8             # processes of a farm's schedule and assemble jobs

Configs merge as Snakemake merges them: a mapping is updated key by key, any other value
replaced; so a mission, a wind level or a farm set to ``null`` is left out, and ``flights: null``
(``--config flights=``) turns the flights off.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from stlmission.kernel._fields import Fields
from stlmission.kernel.errors import InputError

STAGES = ("targets", "allocate", "refine", "report")
OPTION_STAGES = ("allocate", "refine", "report", "simulate", "margin")
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9-]*")
MISSION_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]*")
#: The sweep axes: config key -> (letter in a case's path, or None: always in the path).
AXES = {
    "fleets": None, "separations_m": None, "horizons_s": None,
    "margins_m": "z", "standoffs_m": "o", "scan_speeds_mps": "v",
}  # fmt: skip
#: Keys whose values stay text (--config gives every value as text; numbers are read
#: back from it everywhere else).
_TEXT_KEYS = {"stlmission", "python", "out", "base", "options", "vehicle", "wind", "headings"}


class StudyConfigError(InputError):
    """A study config value that is missing, of the wrong type or out of range."""


def fmt(value: float) -> str:
    """The number as it appears in a case's path: ``3`` for 3.0, ``0.8`` for 0.8."""
    return f"{value:g}"


@dataclass(frozen=True)
class MissionAxis:
    """One base mission of the study and how its cases are generated."""

    name: str
    base: Path
    axes: dict[str, tuple[float, ...] | None]
    home_spacing_m: float
    home_y_m: float
    home_z_m: float
    workspace_margin_m: float
    tasks: int
    sample_period_s: float


@dataclass(frozen=True)
class Case:
    """One plan of the study: a base mission with a fleet size, Γ_dis, deadline and,
    when swept, a margin ζ, a standoff and a scan speed (None: the base mission's)."""

    mission: MissionAxis
    drones: int
    separation_m: float
    horizon_s: float
    margin_m: float | None = None
    standoff_m: float | None = None
    scan_speed_mps: float | None = None

    @property
    def suffix(self) -> str:
        """The swept optional axes, as in the path: ``_z0.3_o10_v1``."""
        values = (self.margin_m, self.standoff_m, self.scan_speed_mps)
        letters = [v for v in AXES.values() if v is not None]
        return "".join(
            f"_{k}{fmt(v)}" for k, v in zip(letters, values, strict=True) if v is not None
        )

    @property
    def path(self) -> str:
        """The case folder under the study's output folder."""
        return (
            f"{self.mission.name}/h{fmt(self.horizon_s)}/d{self.drones}_s{fmt(self.separation_m)}"
            f"{self.suffix}"
        )

    @property
    def group(self) -> str:
        """The figure this case is drawn in: its mission, deadline and optional axes."""
        return f"{self.mission.name}_h{fmt(self.horizon_s)}{self.suffix}"

    def case_options(self) -> list[str]:
        """The make_case.py options of the optional axes."""
        out = []
        for flag, value in (
            ("--margin", self.margin_m),
            ("--standoff", self.standoff_m),
            ("--scan-speed", self.scan_speed_mps),
        ):
            if value is not None:
                out += [flag, repr(value)]
        return out


@dataclass(frozen=True)
class Wind:
    """One wind level of the Monte-Carlo flights (stlmission simulate's ``wind``)."""

    name: str
    mean_mps2: tuple[float, ...]
    gust_std_mps2: tuple[float, ...]
    correlation_time_s: float

    def script_args(self) -> list[str]:
        """The make_scenario.py options for this wind level."""
        return [
            "--gust-std", *map(repr, self.gust_std_mps2), "--mean", *map(repr, self.mean_mps2),
            "--correlation-time", repr(self.correlation_time_s),
        ]  # fmt: skip


@dataclass(frozen=True)
class MarginStudy:
    """The margin study of every plan (``stlmission margin``): its CLI options."""

    vehicle: str
    wind: str
    flights: int
    headings: str | None

    def cli_args(self) -> list[str]:
        args = ["--vehicle", self.vehicle, "--wind", self.wind, "--flights", str(self.flights)]
        return args + (["--headings", self.headings] if self.headings else [])


@dataclass(frozen=True)
class Study:
    """The checked configuration, expanded."""

    cli: str
    python: str | None
    out: Path
    missions: tuple[MissionAxis, ...]
    cases: tuple[Case, ...]
    winds: tuple[Wind, ...]
    seeds: tuple[int, ...]
    options: dict[str, tuple[str, ...]]
    margin: MarginStudy | None
    farms: dict[str, Path]
    farm_out: Path
    farm_threads: int

    def case(self, path: str) -> Case:
        """The case of a case folder (:attr:`Case.path`)."""
        for c in self.cases:
            if c.path == path:
                return c
        raise KeyError(f"{path}: not a case of the study")

    def groups(self) -> dict[str, tuple[Case, ...]]:
        """Figure name -> its cases, in case order."""
        out: dict[str, list[Case]] = {}
        for c in self.cases:
            out.setdefault(c.group, []).append(c)
        return {k: tuple(v) for k, v in out.items()}

    def flights(self) -> list[tuple[Case, Wind, int]]:
        return [(c, w, s) for c in self.cases for w in self.winds for s in self.seeds]


def _coerce(value: Any, key: str = "") -> Any:
    """``--config`` values are text (``fleets=[1,2]`` gives '1', '2'; ``flights=`` None):
    numbers, booleans and null read back from it, except under the text keys."""
    if key in _TEXT_KEYS:
        return value
    if isinstance(value, dict):
        return {k: _coerce(v, str(k)) for k, v in value.items()}
    if isinstance(value, list):
        return [_coerce(v) for v in value]
    if isinstance(value, str):
        try:
            parsed = yaml.safe_load(value)
        except yaml.YAMLError:
            return value
        if parsed is None or isinstance(parsed, (bool, int, float)):
            return parsed
    return value


def _list(f: Fields, key: str) -> Fields:
    """The non-empty list at ``key`` as fields indexed 0, 1, ... (paths ``key[k]``)."""
    value = f.value(key)
    if not isinstance(value, list) or not value:
        f.fail(f"expected a non-empty list, got {value!r}", key)
    return Fields(dict(enumerate(value)), f.source, f.where(key), f.error)


def _integers(f: Fields, key: str, minimum: int) -> tuple[int, ...]:
    items = _list(f, key)
    return tuple(dict.fromkeys(items.integer(k, minimum=minimum) for k in items.data))


def _positives(f: Fields, key: str) -> tuple[float, ...]:
    items = _list(f, key)
    return tuple(dict.fromkeys(items.number(k, exclusive_minimum=0.0) for k in items.data))


def _axis(f: Fields, top: Fields, key: str) -> tuple[float, ...] | tuple[int, ...] | None:
    """A sweep axis of a mission: its own, else the study's (optional axes: None)."""
    where = f if f.has(key) else top
    if AXES[key] is not None and where.value(key, None) is None:
        return None
    if key == "fleets":
        return _integers(where, key, 1)
    return _positives(where, key)


def _mission_size(base: Path, f: Fields) -> tuple[int, float]:
    """Number of tasks and the sample period of a base mission (for the resources)."""
    try:
        data = yaml.safe_load(base.read_text())
        tasks = data.get("tasks", {})
        count = len(tasks.get("pylon", {}).get("targets", [])) + len(
            tasks.get("blades", {}).get("scans", [])
        )
        period = float(data.get("solver", {}).get("sample_period_s", 1.0))
    except (OSError, yaml.YAMLError, AttributeError, TypeError, ValueError) as exc:
        f.fail(f"cannot read the mission {base}: {exc}", "base")
    return count, period


def _mission(name: str, f: Fields, top: Fields, root: Path) -> MissionAxis:
    if not MISSION_NAME.fullmatch(name):
        f.fail("a mission name is letters, digits, '_' and '-'")
    base = Path(f.string("base"))
    base = base if base.is_absolute() else root / base
    tasks, period = _mission_size(base, f)
    axes = {key: _axis(f, top, key) for key in AXES}
    spacing = f.number("home_spacing_m", 25.0, exclusive_minimum=0.0)
    widest = 2 * max(axes["separations_m"] or (0.0,))
    if spacing < widest:
        f.fail(f"expected >= 2 x the largest separation ({widest:g} m), got {spacing:g}",
               "home_spacing_m")  # fmt: skip
    mission = MissionAxis(
        name=name,
        base=base,
        axes=axes,
        home_spacing_m=spacing,
        home_y_m=f.number("home_y_m", -45.0),
        home_z_m=f.number("home_z_m", 2.0),
        workspace_margin_m=f.number("workspace_margin_m", 20.0, minimum=0.0),
        tasks=tasks,
        sample_period_s=period,
    )
    f.finish()
    return mission


def _cases(m: MissionAxis) -> list[Case]:
    def values(key: str) -> tuple[Any, ...]:
        return m.axes[key] or (None,)

    return [
        Case(m, int(n), float(s), float(h), z, o, v)
        for h in values("horizons_s")
        for z in values("margins_m")
        for o in values("standoffs_m")
        for v in values("scan_speeds_mps")
        for s in values("separations_m")
        for n in values("fleets")
    ]


def _winds(f: Fields) -> tuple[Wind, ...]:
    winds = f.sub("winds", {})
    out = []
    for name in winds.data:
        if winds.data[name] is None:  # left out by a config merged on top
            winds.value(name)
            continue
        w = winds.sub(name)
        if not NAME.fullmatch(str(name)):
            w.fail("a wind name is letters, digits and '-'")
        out.append(
            Wind(
                name=str(name),
                mean_mps2=w.vector("mean_mps2", [0, 0, 0]),
                gust_std_mps2=w.vector("gust_std_mps2", minimum=0.0),
                correlation_time_s=w.number("correlation_time_s", 3.0, exclusive_minimum=0.0),
            )
        )
        w.finish()
    return tuple(out)


def _margin(f: Fields) -> MarginStudy | None:
    if f.value("margin", None) is None:
        return None
    m = f.sub("margin")
    study = MarginStudy(
        vehicle=m.string("vehicle", "inspection"),
        wind=m.string("wind", "none"),
        flights=m.integer("flights", 59, minimum=1),
        headings=m.string("headings") if m.value("headings", None) is not None else None,
    )
    m.finish()
    return study


def _farms(f: Fields, root: Path) -> dict[str, Path]:
    farms = f.sub("farms", {})
    out = {}
    for name in farms.data:
        if farms.data[name] is None:  # left out by a config merged on top
            farms.value(name)
            continue
        if not MISSION_NAME.fullmatch(str(name)):
            farms.fail("a farm name is letters, digits, '_' and '-'", str(name))
        path = Path(farms.string(str(name)))
        out[str(name)] = path if path.is_absolute() else root / path
    return out


def load_study(config: Any, source: str, root: Path) -> Study:
    """Check ``config`` (from ``source``) and expand it; relative paths are under ``root``.

    Raises
    ------
    StudyConfigError
        A missing, unknown, mistyped or out-of-range value (one line, with its field).
    """
    top = Fields(_coerce(config), source, error=StudyConfigError)
    missions = top.sub("missions")
    axes = []
    for name in missions.data:
        if missions.data[name] is None:  # left out by a config merged on top
            missions.value(name)
            continue
        axes.append(_mission(str(name), missions.sub(name), top, root))
    if not axes:
        missions.fail("expected at least one mission (not null)")
    for key in AXES:  # read at the top for every mission: known keys, not typos
        top.value(key, None)
    cases = tuple(c for m in axes for c in _cases(m))
    flights = top.sub("flights", {}) if top.value("flights", None) is not None else None
    winds: tuple[Wind, ...] = ()
    seeds: tuple[int, ...] = ()
    if flights is not None:
        winds = _winds(flights)
        seeds = _integers(flights, "seeds", 0) if winds else ()
        flights.value("seeds", None)
        flights.finish()
    options = top.sub("options", {})
    opts: dict[str, tuple[str, ...]] = {}
    for stage in OPTION_STAGES:
        value = options.value(stage, None) or []
        if not isinstance(value, list) or not all(isinstance(v, (str, int, float)) for v in value):
            options.fail("expected a list of CLI arguments", stage)
        opts[stage] = tuple(str(v) for v in value)
    options.finish()
    out = Path(top.string("out", "out/study"))
    farm_out = Path(top.string("farm_out", "out/farms"))
    python = top.value("python", None)
    study = Study(
        cli=top.string("stlmission", "stlmission"),
        python=str(python) if python else None,
        out=out if out.is_absolute() else root / out,
        missions=tuple(axes),
        cases=cases,
        winds=winds,
        seeds=seeds,
        options=opts,
        margin=_margin(top),
        farms=_farms(top, root),
        farm_out=farm_out if farm_out.is_absolute() else root / farm_out,
        farm_threads=top.integer("farm_threads", 8, minimum=1),
    )
    top.finish()
    return study


# Wall seconds per drone x task x 300 s of horizon, measured on this project's loaded 2-core
# machine in the NREL-5MW study (refine 11-13 s at 1 x 13 tasks and 63 s at 4 x 13 with a
# 600 s horizon; report 5-19 s; allocate 2-15 s), and peak memory (a 4-drone flight with 5
# replans: 363 MB). The request is this times a safety factor, at least 5 minutes: a
# cluster kills a job that outlives its request, and other machines and missions differ.
# It is sized for a job with a core of its own: on this machine at a load of 13-16 on 2
# cores refine ran at up to 5 s per unit, past the request (a retry asks for twice).
_SECONDS_PER_UNIT = {"targets": 0.02, "allocate": 0.15, "refine": 0.6, "report": 0.6}
_SAFETY = 5.0
_BASE_MEMORY_MB = {"targets": 400, "allocate": 400, "refine": 500, "report": 400}
_MEMORY_MB_PER_UNIT = {"targets": 0.0, "allocate": 1.0, "refine": 3.0, "report": 1.0}
#: A margin study flies the plan ``flights`` times at 100 Hz on rotorpy: seconds per drone
#: x flight x 300 s of horizon (the mock-up's plan, 2 drones x 90 s, 3 flights: 20.1 s on
#: this machine under load).
_MARGIN_SECONDS_PER_FLIGHT_UNIT = 12.0


def _units(case: Case) -> float:
    """Drones x tasks x (samples / 300): what the optimiser's size grows with."""
    samples = case.horizon_s / case.mission.sample_period_s
    return case.drones * max(case.mission.tasks, 1) * samples / 300.0


def runtime_minutes(stage: str, case: Case, max_replans: int = 5, flights: int = 59) -> int:
    """Runtime request (minutes) of one stage of ``case``; a flight (``simulate``) may
    replan up to ``max_replans`` times, each at most a refine of the rest of the plan; a
    margin study flies the plan ``flights`` times, every drone."""
    if stage == "simulate":
        seconds = (max_replans + 1) * _SECONDS_PER_UNIT["refine"] * _units(case)
    elif stage == "margin":
        seconds = flights * case.drones * _MARGIN_SECONDS_PER_FLIGHT_UNIT * case.horizon_s / 300
    else:
        seconds = _SECONDS_PER_UNIT[stage] * _units(case)
    return max(5, math.ceil(_SAFETY * (seconds + 5.0) / 60.0))


def memory_mb(stage: str, case: Case) -> int:
    """Memory request (MB) of one stage of ``case``."""
    key = "refine" if stage in ("simulate", "margin") else stage
    return int(
        100 * math.ceil((_BASE_MEMORY_MB[key] + _MEMORY_MB_PER_UNIT[key] * _units(case)) / 100)
    )


# A farm's steps, measured on this machine under load: level 1 of an NREL 5-MW turbine
# (its scene and its PyVRP split) ~4 s of one core (43 s for nrel5mw_farm10, --jobs 1);
# extracting a turbine's boxes again (assemble, validate) 3 s; a sortie's four stages as
# a study case's, per drone x task x 300 samples (the sum of the stage rates above), plus
# 3 s per neighbouring turbine whose boxes it extracts and 10 s of start-up. Same safety
# factor and floor.
_FARM_SECONDS_PER_TURBINE = {"schedule": 5.0, "assemble": 3.0, "validate": 3.0}
_FARM_SECONDS_PER_SORTIE = {"schedule": 0.0, "assemble": 1.0, "validate": 1.0}
_FARM_MEMORY_MB_PER_PROCESS = 500
_NEIGHBOUR_SECONDS = 3.0


def farm_minutes(step: str, turbines: int, sorties: int, threads: int) -> int:
    """Runtime request (minutes) of a farm's ``schedule``, ``assemble`` or ``validate``
    job: per turbine in ``threads`` processes, per sortie in one."""
    seconds = (
        _FARM_SECONDS_PER_TURBINE[step] * math.ceil(turbines / threads)
        + _FARM_SECONDS_PER_SORTIE[step] * sorties
    )
    return max(5, math.ceil(_SAFETY * (seconds + 10.0) / 60.0))


def farm_memory_mb(threads: int) -> int:
    """Memory request (MB) of a farm job with ``threads`` processes."""
    return _FARM_MEMORY_MB_PER_PROCESS * (threads + 1)


def _sortie_units(tasks: int, duration_s: float, sample_period_s: float) -> float:
    return max(tasks, 1) * duration_s / sample_period_s / 300.0


def sortie_minutes(tasks: int, duration_s: float, sample_period_s: float, near: int) -> int:
    """Runtime request (minutes) of one sortie (one drone, ``tasks`` tasks, a slot of
    ``duration_s``, ``near`` neighbouring turbines)."""
    rate = sum(_SECONDS_PER_UNIT.values())
    seconds = rate * _sortie_units(tasks, duration_s, sample_period_s) + _NEIGHBOUR_SECONDS * near
    return max(5, math.ceil(_SAFETY * (seconds + 10.0) / 60.0))


def sortie_memory_mb(tasks: int, duration_s: float, sample_period_s: float) -> int:
    """Memory request (MB) of one sortie: the refine stage's."""
    units = _sortie_units(tasks, duration_s, sample_period_s)
    return int(
        100 * math.ceil((_BASE_MEMORY_MB["refine"] + _MEMORY_MB_PER_UNIT["refine"] * units) / 100)
    )
