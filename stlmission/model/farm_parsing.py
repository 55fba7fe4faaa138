"""Reading a farm file field by field into :mod:`stlmission.model.farm`.

The sections a farm shares with a mission (structure, tasks, safety, solver, workspace)
are read by the mission's own readers (:mod:`stlmission.model.mission_parsing`), so they are
checked exactly as a mission's; each turbine's site mission then goes through the
mission's cross-section checks, with its errors reported at the farm's field path.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from stlmission.kernel._fields import Fields
from stlmission.kernel._files import read_input_text
from stlmission.kernel._yaml import load_yaml
from stlmission.kernel.errors import EventError, MissionError
from stlmission.model.farm import (
    _CLOCK,
    _TIME,
    FARM_FORMAT_VERSION,
    MAX_TURBINES,
    Battery,
    DayWindow,
    FarmDrone,
    FarmEvent,
    FarmMission,
    FarmTurbine,
    Station,
    Tasks,
)
from stlmission.model.mission_parsing import (
    _box,
    _build,
    _check_consistency,
    _safety,
    _solver,
    _structure,
    _tasks,
    read_yaml_input,
)


def load_farm(path: str | Path) -> FarmMission:
    """Read and validate a farm YAML file.

    Raises
    ------
    MissionError
        With ``file: field.path: what was expected`` for the first problem found.
    """
    data, source, base_dir = read_yaml_input(path)
    return parse_farm(data, source, base_dir)


def parse_farm(data: Any, source: str, base_dir: str = ".") -> FarmMission:
    """Build a FarmMission from parsed YAML (or a farm plan's embedded ``farm``).

    Raises
    ------
    MissionError
        With ``source: field.path: what was expected`` for the first problem found.
    """
    top = Fields(data, source, error=MissionError)
    version = top.string("format_version", FARM_FORMAT_VERSION)
    if version.split(".")[0] != FARM_FORMAT_VERSION.split(".")[0]:
        top.fail(
            f"farm format {version} is not supported (reads {FARM_FORMAT_VERSION})",
            "format_version",
        )
    window = top.sub("window")
    day = _build(
        window, "", DayWindow, start_s=_clock(window, "start"), end_s=_clock(window, "end")
    )
    window.finish()
    tasks = _tasks_of(top.sub("tasks")) if top.has("tasks") else None
    turbine_items = top.items("turbines")
    if len(turbine_items) > MAX_TURBINES:
        top.fail(f"{len(turbine_items)} turbines, more than the limit of {MAX_TURBINES}")
    farm = _build(
        top,
        "",
        FarmMission,
        name=top.string("name"),
        robustness_threshold=top.number("robustness_threshold", minimum=0),
        window=day,
        workspace=_box(top.sub("workspace")),
        stations=tuple(_station(s) for s in top.items("stations")),
        fleet=tuple(_drone(d) for d in top.items("fleet")),
        turbines=tuple(_turbine(t) for t in turbine_items),
        tasks=tasks,
        safety=_safety(top.sub("safety")),
        solver=_solver(top.sub("solver", {})),
        sortie_slack=top.number("sortie_slack", 1.1, minimum=1),
        base_dir=base_dir,
    )
    top.finish()
    _check_farm(farm, top)
    return farm


def _clock(f: Fields, key: str) -> float:
    text = f.string(key)
    match = _CLOCK.match(text)
    if text == "24:00":
        return 86400.0
    if match is None:
        f.fail(f"expected a time of day HH:MM, got {text!r}", key)
    return 3600.0 * int(match.group(1)) + 60.0 * int(match.group(2))


def _tasks_of(f: Fields) -> Tasks:
    return Tasks(**_tasks(f))


def _station(f: Fields) -> Station:
    raw = f.value("pads_m")
    if not isinstance(raw, list) or not raw:
        f.fail("expected a non-empty list of pad positions [x, y, z]", "pads_m")
    # One Fields per pad, keyed by its index, so an error names stations[i].pads_m[k].
    pads = tuple(
        Fields({f"pads_m[{k}]": pad}, f.source, f.path, f.error).vector(f"pads_m[{k}]")
        for k, pad in enumerate(raw)
    )
    station: Station = _build(
        f,
        "",
        Station,
        name=f.string("name"),
        pads_m=pads,
        swap_s=f.number("swap_s", minimum=0),
        capacity=f.integer("capacity", 1, minimum=1),
    )
    f.finish()
    return station


def _drone(f: Fields) -> FarmDrone:
    b = f.sub("battery")
    battery = _build(
        b,
        "",
        Battery,
        endurance_s=b.number("endurance_s", exclusive_minimum=0),
        reserve_s=b.number("reserve_s", 0.0, minimum=0),
    )
    b.finish()
    drone: FarmDrone = _build(
        f,
        "",
        FarmDrone,
        name=f.string("name"),
        station=f.string("station"),
        max_velocity_mps=f.vector("max_velocity_mps", exclusive_minimum=0),
        max_acceleration_mps2=f.vector("max_acceleration_mps2", exclusive_minimum=0),
        battery=battery,
    )
    f.finish()
    return drone


def _turbine(f: Fields) -> FarmTurbine:
    turbine: FarmTurbine = _build(
        f,
        "",
        FarmTurbine,
        name=f.string("name"),
        structure=_structure(f.sub("structure")),
        tasks=_tasks_of(f.sub("tasks")) if f.has("tasks") else None,
    )
    f.finish()
    return turbine


def _unique(top: Fields, key: str, names: list[str]) -> None:
    for i, name in enumerate(names):
        if names.index(name) != i:
            top.fail(f"duplicate name {name!r}", f"{key}[{i}].name")


def _check_farm(farm: FarmMission, top: Fields) -> None:
    """Checks that involve several sections; then each turbine's site mission is checked
    as a mission is (task names, blades of the turbine, times on the grid)."""
    _unique(top, "stations", [s.name for s in farm.stations])
    _unique(top, "fleet", [d.name for d in farm.fleet])
    _unique(top, "turbines", [t.name for t in farm.turbines])
    stations = [s.name for s in farm.stations]
    for i, turbine in enumerate(farm.turbines):
        if turbine.tasks is None and farm.tasks is None:
            top.fail("no tasks of its own and no farm tasks template", f"turbines[{i}]")
    half = farm.tasks_of(farm.turbines[0]).home_half_size_m
    for i, drone in enumerate(farm.fleet):
        if drone.station not in stations:
            top.fail(
                f"no station is named {drone.station!r} (stations: {', '.join(stations)})",
                f"fleet[{i}].station",
            )
    for i, station in enumerate(farm.stations):
        users = [d.name for d in farm.fleet if d.station == station.name]
        if len(users) > len(station.pads_m):
            top.fail(
                f"{len(users)} drones ({', '.join(users)}) but {len(station.pads_m)} pads: "
                "each drone needs its own pad",
                f"stations[{i}].pads_m",
            )
        for k, pad in enumerate(station.pads_m):
            if not farm.workspace.contains(pad, margin=half):
                top.fail(
                    f"pad {list(pad)} is not inside the workspace (with the home box "
                    f"half-size {half:g} m)",
                    f"stations[{i}].pads_m[{k}]",
                )
    # Every other pad is a keep-out box of half-size separation_m in each sortie's scene
    # (pad_boxes): a drone's own home box must stay clear of them.
    apart = farm.safety.separation_m + half
    pads = [
        (s, k, p) for s, station in enumerate(farm.stations) for k, p in enumerate(station.pads_m)
    ]
    for a, (_, _, first) in enumerate(pads):
        for s, k, second in pads[a + 1 :]:
            gap = max(abs(first[0] - second[0]), abs(first[1] - second[1]))
            if gap <= apart:
                top.fail(
                    f"{gap:.3g} m from another pad along x and y, expected more than "
                    f"safety.separation_m + tasks.home_half_size_m = {apart:g}",
                    f"stations[{s}].pads_m[{k}]",
                )
    for i, turbine in enumerate(farm.turbines):
        where = Fields(top.data, top.source, f"turbines[{i}]", top.error)
        if not farm.workspace.contains(turbine.position_m):
            top.fail(
                f"position {list(turbine.position_m)} is not inside the workspace",
                f"turbines[{i}].structure",
            )
        mission = farm.site_mission(turbine)
        own = turbine.tasks is not None
        try:
            _check_consistency(mission, where if own else top)
        except MissionError as exc:
            raise MissionError(f"{exc} (turbine {turbine.name})") from None


def load_farm_event(path: str, farm: FarmMission, sorties: tuple[str, ...]) -> FarmEvent:
    """Read a farm event YAML file, checked against the farm and its planned sorties.

    Raises
    ------
    EventError
        With ``file: field: what was expected``.
    """
    data = load_yaml(read_input_text(path), path, EventError)
    f = Fields(data, path, error=EventError)
    text = f.string("time")
    match = _TIME.match(text)
    if match is None:
        f.fail(f"expected a time of day HH:MM or HH:MM:SS, got {text!r}", "time")
    time_s = 3600.0 * int(match.group(1)) + 60.0 * int(match.group(2)) + int(match.group(3) or 0)
    kind = f.one_of("lost_drone", "late_sortie")
    lost = f.string("lost_drone") if kind == "lost_drone" else None
    late = f.string("late_sortie") if kind == "late_sortie" else None
    drones = [d.name for d in farm.fleet]
    if lost is not None and lost not in drones:
        f.fail(f"no drone is named {lost!r} (fleet: {', '.join(drones)})", "lost_drone")
    if late is not None and late not in sorties:
        f.fail(f"no sortie is named {late!r} in the farm plan", "late_sortie")
    delay = f.number("delay_s", 0.0, minimum=0) if late is not None else 0.0
    if not farm.window.start_s <= time_s <= farm.window.end_s:
        f.fail("expected a time inside the farm's window", "time")
    f.finish()
    return FarmEvent(time_s, lost, late, delay)
