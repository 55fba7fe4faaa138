"""allocate() on scenes: coverage, schedule, initial guess, errors, artefacts, CLI."""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from stlmission.allocation import Allocation, allocate
from stlmission.allocation.graph import build_task_graph, polyline_times, route_polyline
from stlmission.kernel.artefacts import (
    SCHEMA_VERSIONS,
    dumps,
    load_document,
    make_document,
    make_provenance,
    write_document,
)
from stlmission.kernel.errors import InfeasibleError
from stlmission.model.mission import Drone
from stlmission.model.scene import Obstacle, PylonTask, Scene
from tests.allocation.scenes import mockup_scene
from tests.conftest import run_cli

TOL = 1 + 1e-6


@pytest.fixture(scope="module")
def mockup() -> Scene:
    return mockup_scene()


@pytest.fixture(scope="module")
def mockup_alloc(mockup: Scene) -> Allocation:
    return allocate(mockup)


def random_scene(seed: int) -> Scene:
    """Point tasks around a central box, 2 heterogeneous drones, generous horizon."""
    rng = np.random.default_rng(seed)
    base = mockup_scene()
    fleet = (
        Drone("uav1", (-4.0, -4.0, 0.5), (1.0, 1.0, 0.8), (1.0, 1.0, 0.8)),
        Drone(
            "uav2",
            (4.0, -4.0, 0.5),
            tuple(rng.uniform(0.4, 1.0, 3)),
            tuple(rng.uniform(0.4, 1.0, 3)),
        ),  # type: ignore[arg-type]
    )
    mission = dataclasses.replace(base.mission, fleet=fleet, horizon_s=160.0)
    pylons = []
    for i in range(int(rng.integers(2, 5))):
        while True:
            c = rng.uniform([-5, -5, 0.5], [5, 5, 6])
            if np.max(np.abs(c[:2])) > 1.6:
                break
        h = 0.25
        pylons.append(PylonTask(f"t{i}", tuple(c), tuple(c - h), tuple(c + h), 3.0, 1.0, 1.0))  # type: ignore[arg-type]
    obstacle = Obstacle("tower", "tower", (-1.0, -1.0, 0.0), (1.0, 1.0, 5.0))
    return Scene(mission, base.structure, (obstacle,), tuple(pylons), base.scans[:1], 1.0)


def check_allocation(scene: Scene, alloc: Allocation) -> None:
    mission = scene.mission
    T = mission.solver.segment_time_s
    graph = build_task_graph(scene, mission.solver.grid)
    done = [v.task for r in alloc.routes for v in r.visits]
    assert sorted(set(done)) == sorted(scene.task_names)
    boxes = {p.name: (p.lo, p.hi) for p in scene.pylons} | {
        s.name: (s.lo, s.hi) for s in scene.scans
    }
    node_of = {(n.task, n.reversed): k for k, n in enumerate(graph.nodes, start=1)}
    for d, (route, drone) in enumerate(zip(alloc.routes, mission.fleet)):
        assert route.drone == drone.name
        assert len(route.legs) == len(route.visits) + 1
        clock = 0.0
        prev_exit = d
        for visit, leg in zip(route.visits, route.legs):
            node = graph.nodes[node_of[(visit.task, visit.reversed)] - 1]
            estimate = polyline_times(
                route_polyline(graph, prev_exit, node.entry, d),
                np.asarray(drone.max_velocity_mps),
                np.asarray(drone.max_acceleration_mps2),
            )[-1]
            assert leg.depart_s == pytest.approx(clock)
            assert visit.arrive_s - clock >= estimate - 1e-9  # travel time >= the estimate
            assert visit.start_s >= visit.arrive_s - 1e-9
            assert visit.start_s / T == pytest.approx(round(visit.start_s / T))
            dwell = next(t.dwell_s for t in (*scene.pylons, *scene.scans) if t.name == visit.task)
            assert visit.end_s - visit.start_s >= T * math.ceil(dwell / T - 1e-9) - 1e-9
            clock = visit.end_s
            prev_exit = node.exit
        assert route.return_s >= route.legs[-1].arrive_s - 1e-9
        assert route.return_s <= mission.horizon_s
        w = alloc.guess(drone.name)
        assert w.positions[0] == pytest.approx(drone.home_m)
        assert w.end_time_s == pytest.approx(mission.horizon_s)
        s = w.sample(0.01)
        assert (np.abs(s.v).max(axis=0) <= np.asarray(drone.max_velocity_mps) * TOL).all()
        assert (np.abs(s.a).max(axis=0) <= np.asarray(drone.max_acceleration_mps2) * TOL).all()
        t = w.start_time_s + T * np.arange(w.segments + 1)
        for visit in route.visits:
            lo, hi = boxes[visit.task]
            ks = (t >= visit.start_s - 1e-9) & (t <= visit.end_s + 1e-9)
            assert ks.any()
            inside = (w.positions[ks] >= np.asarray(lo) - 1e-7) & (
                w.positions[ks] <= np.asarray(hi) + 1e-7
            )
            assert inside.all(), visit
        home = t >= route.return_s - 1e-9
        assert np.abs(w.positions[home] - drone.home_m).max() <= mission.home_half_size_m
        assert np.abs(w.velocities[home]).max() <= 1e-6


def test_mockup_allocation(mockup: Scene, mockup_alloc: Allocation) -> None:
    check_allocation(mockup, mockup_alloc)
    assert mockup_alloc.objective == "makespan"
    assert all(r.visits for r in mockup_alloc.routes)  # the fleet shares work
    assert mockup_alloc.makespan_s == max(r.return_s for r in mockup_alloc.routes)
    assert "makespan" in mockup_alloc.summary()


@pytest.mark.parametrize("seed", range(4))
def test_random_scenes(seed: int) -> None:
    scene = random_scene(seed)
    for exact in (False, True):
        check_allocation(scene, allocate(scene, exact=exact, time_limit_s=20))


def test_exact_mode_not_worse(mockup: Scene, mockup_alloc: Allocation) -> None:
    exact = allocate(mockup, exact=True, objective="makespan", time_limit_s=60)
    assert exact.milp.proven_optimal and exact.milp.subtours_repaired == 0
    assert exact.milp.objective_value <= mockup_alloc.milp.objective_value + 1e-9
    assert mockup_alloc.milp.bound is not None
    assert mockup_alloc.milp.bound <= exact.milp.objective_value + 1e-6


def test_slower_drone_gets_less_work() -> None:
    base = random_scene(0)
    fast = Drone("fast", (-1.0, -4.0, 0.5), (1.0, 1.0, 1.0), (1.0, 1.0, 1.0))
    slow = Drone("slow", (1.0, -4.0, 0.5), (0.3, 0.3, 0.3), (0.3, 0.3, 0.3))
    rng = np.random.default_rng(5)
    pylons = []
    for i in range(6):
        c = np.array([rng.uniform(-5, 5), rng.uniform(2, 5), rng.uniform(1, 5)])
        pylons.append(PylonTask(f"t{i}", tuple(c), tuple(c - 0.25), tuple(c + 0.25), 2.0, 1.0, 1.0))  # type: ignore[arg-type]
    mission = dataclasses.replace(base.mission, fleet=(fast, slow), horizon_s=300.0, blades=None)
    scene = Scene(mission, base.structure, (), tuple(pylons), (), 1.0)
    alloc = allocate(scene, objective="makespan", exact=True)
    work = {r.drone: len(r.visits) for r in alloc.routes}
    assert 0 < work["slow"] < work["fast"]
    # Total time alone gives everything to the fastest drone (the brief's warning).
    total = allocate(scene, objective="total", exact=True)
    assert {r.drone: len(r.visits) for r in total.routes}["slow"] == 0


def test_deadline_too_short(mockup: Scene) -> None:
    short = dataclasses.replace(mockup.mission, horizon_s=20.0)
    scene = dataclasses.replace(mockup, mission=short)
    # Proven: a task no drone can do and be home within the horizon.
    with pytest.raises(
        InfeasibleError, match=r"task \w+ cannot be done: .*uav\d, .* s needed, horizon_s = 20 s"
    ):
        allocate(scene)
    with pytest.raises(InfeasibleError, match="horizon_s = 20 s"):
        allocate(scene, objective="total")


def test_round_trip_and_determinism(
    mockup: Scene, mockup_alloc: Allocation, tmp_path: Path
) -> None:
    def write(alloc: Allocation, name: str) -> Path:
        doc = make_document("allocation", alloc.to_dict(), make_provenance("allocate", {}))
        write_document(doc, tmp_path / name)
        return tmp_path / name

    first = write(mockup_alloc, "a.json")
    loaded = Allocation.from_dict(load_document(first, "allocation").data)
    again = write(loaded, "b.json")
    assert Allocation.from_dict(load_document(again, "allocation").data) == loaded
    assert first.read_bytes() == again.read_bytes()
    second = write(allocate(mockup), "c.json")

    def body(path: Path) -> str:
        data = json.loads(path.read_text())
        data.pop("timings")
        return dumps(data)

    assert body(first) == body(second)
    assert loaded == mockup_alloc


def test_endurance_is_checked(mockup: Scene) -> None:
    fleet = tuple(dataclasses.replace(d, endurance_s=15.0) for d in mockup.mission.fleet)
    scene = dataclasses.replace(mockup, mission=dataclasses.replace(mockup.mission, fleet=fleet))
    with pytest.raises(InfeasibleError, match="endurance"):
        allocate(scene)


def _targets_file(scene: Scene, path: Path) -> Path:
    doc = make_document("targets", scene.to_dict(), make_provenance("targets", {}))
    write_document(doc, path)
    return path


def test_cli_allocate(mockup: Scene, tmp_path: Path) -> None:
    targets = _targets_file(mockup, tmp_path / "targets.json")
    out = tmp_path / "allocation.json"
    proc = run_cli(
        "allocate", str(targets), "-o", str(out), "--objective", "total", "--time-limit", "20"
    )
    assert proc.returncode == 0, proc.stderr
    assert "allocation (PyVRP, minimising total)" in proc.stderr
    doc = load_document(out, "allocation")
    assert doc.provenance["inputs"]["targets"] == load_document(targets).sha256
    assert set(doc.provenance["solvers"]) == {"highs", "cvxpy", "pyvrp"}
    assert doc.schema_version == SCHEMA_VERSIONS["allocation"]
    body = doc.data
    assert 0 <= body["lower_bound_s"] <= sum(r["return_s"] for r in body["routes"])
    assert 0 <= body["gap"] <= 1
    assert body["allocator"]["method"] == "pyvrp" and body["milp"]["status"] == "heuristic"
    assert run_cli("validate", str(targets), str(out)).returncode == 0
    piped = run_cli("allocate", str(targets), "-o", "-", "--exact", "--objective", "total")
    assert piped.returncode == 0
    assert json.loads(piped.stdout)["mode"] == "exact"


def test_cli_infeasible_deadline(mockup: Scene, tmp_path: Path) -> None:
    short = dataclasses.replace(mockup, mission=dataclasses.replace(mockup.mission, horizon_s=20.0))
    targets = _targets_file(short, tmp_path / "targets.json")
    out = tmp_path / "allocation.json"
    proc = run_cli("allocate", str(targets), "-o", str(out))
    assert proc.returncode == 3
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("stlmission: error")]
    assert len(lines) == 1 and "horizon_s = 20 s" in lines[0]
    assert not out.exists()
    # validate proves it before any search, naming the mission file, with the same exit code.
    mission = tmp_path / "short.yaml"
    mission.write_text(yaml.safe_dump(short.mission.to_dict()))
    checked = run_cli("validate", str(mission))
    assert checked.returncode == 3
    assert re.fullmatch(
        rf"stlmission: error: {re.escape(str(mission))}: task \w+ cannot be done: .*uav\d, "
        r".* s needed, horizon_s = 20 s\); lengthen horizon_s.*",
        checked.stderr.strip(),
    ), checked.stderr


def test_cli_bad_objective(mockup: Scene, tmp_path: Path) -> None:
    targets = _targets_file(mockup, tmp_path / "targets.json")
    proc = run_cli("allocate", str(targets), "--objective", "fastest")
    assert proc.returncode == 2


def _geometry_scene(name: str) -> Scene:
    geometry = pytest.importorskip(
        "stlmission.geometry", reason="stlmission.geometry not available"
    )
    from stlmission.model.mission_parsing import load_mission
    from tests.conftest import MISSIONS

    return geometry.extract_scene(load_mission(MISSIONS / name))


def test_shipped_mockup_shares_work() -> None:
    scene = _geometry_scene("mockup_2uav.yaml")
    alloc = allocate(scene)
    check_allocation(scene, alloc)
    assert all(len(r.visits) >= 1 for r in alloc.routes)


@pytest.mark.slow
def test_shipped_nrel_shares_work() -> None:
    scene = _geometry_scene("nrel5mw_3uav.yaml")
    alloc = allocate(scene)
    check_allocation(scene, alloc)
    assert all(len(r.visits) >= 1 for r in alloc.routes)


def test_hand_made_nrel_scene_routes_clear_obstacles() -> None:
    from stlmission.allocation.graph import segments_hit_boxes
    from tests.allocation.scenes import nrel_scene

    scene = nrel_scene()
    graph = build_task_graph(scene, scene.mission.solver.grid)
    lo = np.array([o.lo for o in scene.obstacles])
    hi = np.array([o.hi for o in scene.obstacles])
    for a in range(len(graph.points)):
        for b in range(len(graph.points)):
            for d in (None, *range(graph.drones)):
                if a != b:
                    poly = route_polyline(graph, a, b, d)
                    assert not segments_hit_boxes(poly[:-1], poly[1:], lo, hi).any()
