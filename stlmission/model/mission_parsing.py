"""Reading a mission: the YAML layout, field by field, into :mod:`stlmission.model.mission`.

Each section is read through :class:`~stlmission.kernel._fields.Fields` (unknown keys, wrong
types and out-of-range numbers name the field path), then built into its frozen
dataclass, whose own validation (a :class:`~stlmission.model._checks.FieldError`) is reported
with the same path. :func:`parse_mission` ends with the checks that involve several
sections (problem size, names, homes, task times on the sample grid).
:func:`load_mission` (a file) and :func:`mission_from_dict` (parsed YAML or an artefact's
``mission``) are the public entry points.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, TypeVar

from stlmission.kernel._fields import Fields
from stlmission.kernel._files import read_input_text
from stlmission.kernel._yaml import load_yaml
from stlmission.kernel.errors import InputError, MissionError
from stlmission.maths.stl.parser import MAX_CLAUSE_NUMBER, parse
from stlmission.model._checks import FieldError
from stlmission.model.camera import Camera, Imaging
from stlmission.model.mission import (
    BLADE_SIDES,
    BYTES_PER_DRONE_SAMPLE,
    FLIGHT_CONTROLLERS,
    MAX_DRONE_SAMPLES,
    MAX_EXTRA_CLAUSES,
    MISSION_FORMAT_VERSION,
    ROTATION_SENSES,
    BladeScan,
    BladeTasks,
    Box,
    Drone,
    FlightSettings,
    MeshStructure,
    Mission,
    PylonTarget,
    PylonTasks,
    Safety,
    SolverSettings,
    Structure,
    Turbine,
)

T = TypeVar("T")


def parse_mission(data: Any, source: str, base_dir: str = ".") -> Mission:
    """Build a Mission from the parsed YAML (or an artefact's embedded ``mission``).

    Raises
    ------
    MissionError
        With ``source: field.path: what was expected`` for the first problem found.
    """
    top = Fields(data, source, error=MissionError)
    if top.has("turbines"):
        top.fail("this is a farm file (it has turbines): plan it with stlmission farm")
    version = top.string("format_version", MISSION_FORMAT_VERSION)
    if version.split(".")[0] != MISSION_FORMAT_VERSION.split(".")[0]:
        top.fail(
            f"mission format {version} is not supported (reads {MISSION_FORMAT_VERSION})",
            "format_version",
        )
    mission = _build(
        top,
        "",
        Mission,
        name=top.string("name"),
        horizon_s=top.number("horizon_s", exclusive_minimum=0),
        robustness_threshold=top.number("robustness_threshold", minimum=0),
        workspace=_box(top.sub("workspace")),
        fleet=tuple(_drone(f) for f in top.items("fleet")),
        structure=_structure(top.sub("structure")),
        **_tasks(top.sub("tasks")),
        safety=_safety(top.sub("safety")),
        solver=_solver(top.sub("solver", {})),
        weights=top.number_map("weights"),
        extra_clauses=top.strings("extra_clauses", []),
        camera=_camera(top.sub("camera")) if top.has("camera") else None,
        flight=_flight(top.sub("flight")) if top.has("flight") else None,
        base_dir=base_dir,
        source=source,
    )
    top.finish()
    _check_consistency(mission, top)
    return mission


def _build(where: Fields, key: str, cls: type[T], **kwargs: Any) -> T:
    """Construct ``cls``; a FieldError from its validation is reported with its path."""
    try:
        return cls(**kwargs)
    except FieldError as exc:
        location = f"{where.where()}.{exc.field_name}" if where.path else exc.field_name
        raise MissionError(f"{where.source}: {location}: {exc}") from None


def _box(f: Fields) -> Box:
    box: Box = _build(f, "", Box, lo=f.vector("min_m"), hi=f.vector("max_m"))
    f.finish()
    return box


def _drone(f: Fields) -> Drone:
    drone: Drone = _build(
        f,
        "",
        Drone,
        name=f.string("name"),
        home_m=f.vector("home_m"),
        max_velocity_mps=f.vector("max_velocity_mps", exclusive_minimum=0),
        max_acceleration_mps2=f.vector("max_acceleration_mps2", exclusive_minimum=0),
        endurance_s=f.optional_number("endurance_s", exclusive_minimum=0),
        camera=_camera(f.sub("camera")) if f.has("camera") else None,
    )
    f.finish()
    return drone


def _camera(f: Fields) -> Camera:
    # The two yaw limits are close names: known up front, neither is taken for a typo
    # of the other when it is missing.
    f.has("max_yaw_rate_degps")
    f.has("max_yaw_acceleration_degps2")
    resolution = f.vector("resolution_px", length=2, minimum=1)
    if not all(float(n).is_integer() for n in resolution):
        f.fail(f"expected whole pixel counts, got {list(resolution)}", "resolution_px")
    camera: Camera = _build(
        f,
        "",
        Camera,
        resolution_px=tuple(int(n) for n in resolution),
        focal_length_mm=f.number("focal_length_mm", exclusive_minimum=0),
        gimbal_pitch_range_deg=f.vector("gimbal_pitch_range_deg", length=2),
        min_trigger_interval_s=f.number("min_trigger_interval_s", exclusive_minimum=0),
        max_yaw_rate_degps=f.number("max_yaw_rate_degps", exclusive_minimum=0),
        max_yaw_acceleration_degps2=f.number("max_yaw_acceleration_degps2", exclusive_minimum=0),
        sensor_size_mm=(
            f.vector("sensor_size_mm", length=2, exclusive_minimum=0)
            if f.has("sensor_size_mm")
            else None
        ),
        field_of_view_deg=(
            f.vector("field_of_view_deg", length=2, exclusive_minimum=0)
            if f.has("field_of_view_deg")
            else None
        ),
        model=f.string("model") if f.has("model") else None,
    )
    f.finish()
    return camera


def _imaging(f: Fields) -> Imaging:
    imaging: Imaging = _build(
        f,
        "",
        Imaging,
        max_gsd_mm=f.number("max_gsd_mm", exclusive_minimum=0),
        forward_overlap=f.number("forward_overlap", minimum=0),
        max_incidence_deg=f.number("max_incidence_deg", exclusive_minimum=0),
        pointing_tolerance_m=f.number("pointing_tolerance_m", exclusive_minimum=0),
        patch_radius_m=f.number("patch_radius_m", 1.0, exclusive_minimum=0),
        min_coverage=f.number("min_coverage", 0.95, exclusive_minimum=0, maximum=1),
    )
    f.finish()
    return imaging


def _structure(f: Fields) -> Structure:
    if f.one_of("turbine", "mesh") == "turbine":
        t = f.sub("turbine", {})
        d = Turbine()
        turbine: Turbine = _build(
            t,
            "",
            Turbine,
            position_m=t.vector("position_m", list(d.position_m)),
            yaw_deg=t.number("yaw_deg", d.yaw_deg),
            hub_height_m=t.number("hub_height_m", d.hub_height_m, exclusive_minimum=0),
            tower_base_radius_m=t.number("tower_base_radius_m", d.tower_base_radius_m),
            tower_top_radius_m=t.number("tower_top_radius_m", d.tower_top_radius_m),
            nacelle_size_m=t.vector("nacelle_size_m", list(d.nacelle_size_m)),
            overhang_m=t.number("overhang_m", d.overhang_m),
            hub_radius_m=t.number("hub_radius_m", d.hub_radius_m),
            blade_count=t.integer("blade_count", d.blade_count, minimum=1),
            blade_length_m=t.number("blade_length_m", d.blade_length_m),
            blade_root_chord_m=t.number("blade_root_chord_m", d.blade_root_chord_m),
            blade_max_chord_m=t.number("blade_max_chord_m", d.blade_max_chord_m),
            blade_max_chord_span_m=t.number("blade_max_chord_span_m", d.blade_max_chord_span_m),
            blade_tip_chord_m=t.number("blade_tip_chord_m", d.blade_tip_chord_m),
            blade_thickness_ratio=t.number("blade_thickness_ratio", d.blade_thickness_ratio),
            rotor_azimuth_deg=t.number("rotor_azimuth_deg", d.rotor_azimuth_deg),
            rotation=t.string("rotation", d.rotation, choices=ROTATION_SENSES),
        )
        t.finish()
        f.finish()
        return turbine
    m = f.sub("mesh")
    mesh: MeshStructure = _build(
        m,
        "",
        MeshStructure,
        path=m.string("path"),
        scale_m_per_unit=m.number("scale_m_per_unit", 1.0, exclusive_minimum=0),
        position_m=m.vector("position_m", [0.0, 0.0, 0.0]),
        yaw_deg=m.number("yaw_deg", 0.0),
        rotation=m.string("rotation", "clockwise", choices=ROTATION_SENSES),
        rotor_azimuth_deg=m.optional_number("rotor_azimuth_deg"),
    )
    m.finish()
    f.finish()
    return mesh


def _tasks(f: Fields) -> dict[str, Any]:
    pylon = blades = None
    if f.has("pylon"):
        p = f.sub("pylon")
        targets = []
        for i, t in enumerate(p.items("targets")):
            targets.append(
                _build(
                    t,
                    "",
                    PylonTarget,
                    name=t.string("name", f"pylon_{i + 1}"),
                    height_m=t.number("height_m", exclusive_minimum=0),
                    azimuth_deg=t.number("azimuth_deg"),
                )
            )
            t.finish()
        pylon = _build(
            p,
            "",
            PylonTasks,
            standoff_m=p.number("standoff_m", exclusive_minimum=0),
            dwell_s=p.number("dwell_s", exclusive_minimum=0),
            half_size_m=p.number("half_size_m", exclusive_minimum=0),
            targets=tuple(targets),
            imaging=_imaging(p.sub("imaging")) if p.has("imaging") else None,
        )
        p.finish()
    if f.has("blades"):
        b = f.sub("blades")
        scans = []
        for s in b.items("scans"):
            blade = s.integer("blade", minimum=1)
            side = s.string("side", choices=BLADE_SIDES)
            scans.append(
                _build(
                    s,
                    "",
                    BladeScan,
                    name=s.string("name", f"blade{blade}_{side}"),
                    blade=blade,
                    side=side,
                )
            )
            s.finish()
        blades = _build(
            b,
            "",
            BladeTasks,
            standoff_m=b.number("standoff_m", exclusive_minimum=0),
            tolerance_m=b.number("tolerance_m", exclusive_minimum=0),
            dwell_s=b.number("dwell_s", exclusive_minimum=0),
            max_scan_speed_mps=b.number("max_scan_speed_mps", exclusive_minimum=0),
            span_start_m=b.number("span_start_m", minimum=0),
            span_end_m=b.number("span_end_m", exclusive_minimum=0),
            scans=tuple(scans),
            imaging=_imaging(b.sub("imaging")) if b.has("imaging") else None,
        )
        b.finish()
    result = {
        "home_half_size_m": f.number("home_half_size_m", exclusive_minimum=0),
        "home_hold_s": f.number("home_hold_s", 5.0, exclusive_minimum=0),
        "pylon": pylon,
        "blades": blades,
    }
    f.finish()
    return result


def _safety(f: Fields) -> Safety:
    safety: Safety = _build(
        f,
        "",
        Safety,
        separation_m=f.number("separation_m", exclusive_minimum=0),
        obstacle_margin_m=f.number("obstacle_margin_m", exclusive_minimum=0),
    )
    f.finish()
    return safety


def _solver(f: Fields) -> SolverSettings:
    d = SolverSettings()
    solver: SolverSettings = _build(
        f,
        "",
        SolverSettings,
        segment_time_s=f.number("segment_time_s", d.segment_time_s, exclusive_minimum=0),
        sample_period_s=f.number("sample_period_s", d.sample_period_s, exclusive_minimum=0),
        smoothing=f.number("smoothing", d.smoothing, exclusive_minimum=0),
        max_iterations=f.integer("max_iterations", d.max_iterations, minimum=1),
        allocation_objective=f.string(
            "allocation_objective", d.allocation_objective, choices=("makespan", "total")
        ),
        allocation_time_limit_s=f.number(
            "allocation_time_limit_s", d.allocation_time_limit_s, exclusive_minimum=0
        ),
        seed=f.integer("seed", d.seed, minimum=0),
    )
    f.finish()
    return solver


def _flight(f: Fields) -> FlightSettings:
    d = FlightSettings("crazyflie")
    wind = f.sub("wind", {})
    flight: FlightSettings = _build(
        f,
        "",
        FlightSettings,
        vehicle=f.string("vehicle"),
        controller=f.string("controller", d.controller, choices=FLIGHT_CONTROLLERS),
        wind_mean_mps=wind.number("mean_mps", d.wind_mean_mps, minimum=0),
        wind_gust_mps=wind.number("gust_mps", d.wind_gust_mps, minimum=0),
        wind_headings_deg=wind.numbers("headings_deg", list(d.wind_headings_deg)),
        flights=f.integer("flights", d.flights, minimum=1),
        confidence=f.number("confidence", d.confidence, exclusive_minimum=0, maximum=1),
        max_rounds=f.integer("max_rounds", d.max_rounds, minimum=1),
        rate_hz=f.number("rate_hz", d.rate_hz, exclusive_minimum=0),
    )
    wind.finish()
    f.finish()
    return flight


def _check_size(m: Mission, top: Fields) -> None:
    """Refuse, before any work, a mission whose problem would exhaust the machine."""
    samples = (m.horizon_s / m.solver.sample_period_s + 1) * len(m.fleet)
    if samples > MAX_DRONE_SAMPLES:
        gigabytes = samples * BYTES_PER_DRONE_SAMPLE / 1e9
        top.fail(
            f"horizon_s / sample_period_s x {len(m.fleet)} drones = {samples:,.0f} samples "
            f"(roughly {gigabytes:,.0f} GB to optimise), more than the limit of "
            f"{MAX_DRONE_SAMPLES:,}: use a longer period",
            "solver.sample_period_s",
        )
    if len(m.extra_clauses) > MAX_EXTRA_CLAUSES:
        top.fail(
            f"{len(m.extra_clauses)} clauses, more than the limit of {MAX_EXTRA_CLAUSES}",
            "extra_clauses",
        )

    for i, text in enumerate(m.extra_clauses):  # SpecError: file, clause, line and column
        parse(text, source=f"{top.source}: extra_clauses[{i}]", max_magnitude=MAX_CLAUSE_NUMBER)


def _check_consistency(m: Mission, top: Fields) -> None:
    """Checks that involve several sections."""
    _check_size(m, top)
    names = [d.name for d in m.fleet]
    for i, drone in enumerate(m.fleet):
        if names.index(drone.name) != i:
            top.fail(f"duplicate drone name {drone.name!r}", f"fleet[{i}].name")
        if not m.workspace.contains(drone.home_m, margin=m.home_half_size_m):
            top.fail(
                f"home {list(drone.home_m)} is not inside the workspace "
                f"(with the home box half-size {m.home_half_size_m:g} m)",
                f"fleet[{i}].home_m",
            )
    for i, a in enumerate(m.fleet):
        for b in m.fleet[i + 1 :]:
            gap = math.dist(a.home_m, b.home_m)
            if gap < m.safety.separation_m:
                top.fail(
                    f"homes of {a.name} and {b.name} are {gap:.3g} m apart, closer than "
                    f"safety.separation_m = {m.safety.separation_m:g}",
                    f"fleet[{names.index(b.name)}].home_m",
                )
    _check_camera(m, top)
    tasks = m.task_names
    if not tasks:
        top.fail("expected at least one pylon target or blade scan", "tasks")
    for name in tasks:
        if tasks.count(name) > 1 or name in names:
            top.fail(f"task name {name!r} is used twice", "tasks")
    if m.blades and isinstance(m.structure, Turbine):
        for i, scan in enumerate(m.blades.scans):
            if scan.blade > m.structure.blade_count:
                top.fail(
                    f"blade {scan.blade} does not exist (the turbine has "
                    f"{m.structure.blade_count} blades)",
                    f"tasks.blades.scans[{i}].blade",
                )
        if m.blades.span_end_m > m.structure.blade_length_m:
            top.fail(
                f"expected span_end_m <= blade_length_m = {m.structure.blade_length_m:g}",
                "tasks.blades.span_end_m",
            )
    for key in m.weights:
        if key not in tasks:
            top.fail(f"no task is named {key!r} (tasks: {', '.join(tasks)})", f"weights.{key}")
    # Every task's window ends at horizon_s - dwell, and after its dwell the drone still
    # has to fly home and hold there: a horizon within the longest dwell plus the hold
    # leaves a task no time (its window would end before it starts).
    dwells = [("tasks.pylon.dwell_s", m.pylon.dwell_s)] if m.pylon else []
    dwells += [("tasks.blades.dwell_s", m.blades.dwell_s)] if m.blades else []
    longest, dwell = max(dwells, key=lambda named: named[1])
    if m.horizon_s <= dwell + m.home_hold_s:
        top.fail(
            f"expected horizon_s > {longest} + tasks.home_hold_s = "
            f"{dwell:g} + {m.home_hold_s:g} s, got {m.horizon_s:g}",
            "horizon_s",
        )
    step = m.solver.segment_time_s
    if abs(m.horizon_s / step - round(m.horizon_s / step)) > 1e-9:
        top.fail(f"expected a multiple of solver.segment_time_s = {step:g}", "horizon_s")
    # The formula's intervals are evaluated on the sample grid: a dwell between two
    # samples would leave an interval with no sample in it, found only at refine.
    period = m.solver.sample_period_s
    timed = [("tasks.home_hold_s", m.home_hold_s)]
    timed += [("tasks.pylon.dwell_s", m.pylon.dwell_s)] if m.pylon else []
    timed += [("tasks.blades.dwell_s", m.blades.dwell_s)] if m.blades else []
    for where, value in timed:
        if abs(value / period - round(value / period)) > 1e-9:
            top.fail(
                f"{value:g} s is not a multiple of solver.sample_period_s = {period:g} "
                "(task times must fall on the sample grid)",
                where,
            )


def _check_camera(m: Mission, top: Fields) -> None:
    """A camera mission: every drone has a camera and every task section its imaging."""
    with_camera = [d.name for d in m.fleet if m.camera_of(d.name) is not None]
    if with_camera and len(with_camera) < len(m.fleet):
        i = next(i for i, d in enumerate(m.fleet) if d.name not in with_camera)
        top.fail("expected a camera (its own or the fleet's 'camera')", f"fleet[{i}].camera")
    sections = [("pylon", m.pylon), ("blades", m.blades)]
    for key, section in sections:
        if section is None:
            continue
        if with_camera and section.imaging is None:
            top.fail("required field is missing (the fleet has cameras)", f"tasks.{key}.imaging")
        if not with_camera and section.imaging is not None:
            top.fail(
                "expected a camera on the fleet ('camera') for imaging", f"tasks.{key}.imaging"
            )


def load_mission(path: str | Path) -> Mission:
    """Read and validate a mission YAML file (``-`` reads stdin).

    Raises
    ------
    MissionError
        With ``file: field.path: what was expected`` for the first problem found.
    """
    data, source, base_dir = read_yaml_input(path)
    return mission_from_dict(data, source, base_dir)


def read_yaml_input(path: str | Path) -> tuple[Any, str, str]:
    """The parsed YAML of a mission-like file (``-``: stdin), its name for messages and
    the folder relative paths in it are resolved against.

    Raises
    ------
    MissionError
        The file cannot be read as YAML (I/O failures stay exit 5).
    """
    source = "<stdin>" if str(path) == "-" else str(path)
    try:
        text = read_input_text(path)
    except MissionError:
        raise
    except InputError as exc:  # keep the mission class (exit 2); I/O failures stay exit 5
        raise MissionError(str(exc)) from None
    base_dir = "." if str(path) == "-" else str(Path(path).resolve().parent)
    return load_yaml(text, source, MissionError), source, base_dir


def mission_from_dict(data: Any, source: str, base_dir: str = ".") -> Mission:
    """Build a Mission from the parsed YAML (or an artefact's embedded ``mission``)."""
    return parse_mission(data, source, base_dir)
