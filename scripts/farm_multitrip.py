"""Can PyVRP's multi-trip model (reload depots) plan a farm's sorties? A measurement.

PyVRP 0.14 limits a route's *duration* (``shift_duration``, ``max_distance``) over the
whole route, i.e. a drone's whole day, and a *trip* only by its load (``capacity``,
reset at a reload depot). A battery is a limit on each trip's duration. The only way to
say it is a load proxy: each client delivers ``q_j`` and a trip carries at most the
usable battery. This script builds the farm's multi-trip model (one depot = the
station, itself the reload depot with the swap as its service duration; every task node
of every turbine a client; times between turbines through the station) with two
proxies and measures what the trips it returns really take:

* ``optimistic``: ``q_j`` = the cheapest way into node ``j``, capacity = usable battery
  minus the landing hold minus the cheapest return: every real trip costs at least its
  load, so trips can break the battery;
* ``safe``: ``q_j`` = the dearest way into ``j`` (from the station or a node of its
  turbine), capacity = usable minus hold minus the dearest return: no trip breaks the
  battery, but each is charged more than it takes.

It prints, per proxy, the trips, how many break the usable battery and by how much,
and the total flying time, next to the two-level scheme of ``stlmission farm``.

    python scripts/farm_multitrip.py missions/farms/nrel5mw_farm10.yaml
"""

from __future__ import annotations

import sys

import numpy as np


def main(path: str) -> None:
    import pyvrp
    from pyvrp.stop import MaxIterations

    from stlmission.allocation.graph import build_task_graph
    from stlmission.allocation.problem import routing_problem
    from stlmission.farm.sorties import schedule, turbine_sorties
    from stlmission.geometry import extract_scene
    from stlmission.model.farm_parsing import load_farm

    farm = load_farm(path)
    station = farm.stations[0]
    hold = farm.tasks_of(farm.turbines[0]).home_hold_s
    usable = min(d.battery.usable_s for d in farm.fleet) - hold
    blocks = []  # (turbine, slowest weights (n+1, n+1), node_task, task nodes)
    for t in farm.turbines:
        mission = farm.site_mission(t)
        scene = extract_scene(mission)
        problem = routing_problem(
            scene, build_task_graph(scene, mission.solver.grid), grid=mission.solver.grid
        )
        blocks.append((t.name, problem.weights.max(axis=0), problem.task_nodes()))
    sizes = [w.shape[0] - 1 for _, w, _ in blocks]
    n = sum(sizes)
    offset = np.cumsum([0, *sizes])
    big = np.zeros((n + 1, n + 1))
    for b, (_, w, _) in enumerate(blocks):
        sl = slice(1 + offset[b], 1 + offset[b + 1])
        big[0, sl], big[sl, 0], big[sl, sl] = w[0, 1:], w[1:, 0], w[1:, 1:]
        for c, (_, u, _) in enumerate(blocks):
            if c != b:  # via the station
                other = slice(1 + offset[c], 1 + offset[c + 1])
                big[sl, other] = w[1:, 0][:, None] + u[0, 1:][None, :]
    np.fill_diagonal(big, 0.0)
    same = np.zeros_like(big, dtype=bool)  # arcs inside a turbine, or from the station
    for b in range(len(blocks)):
        sl = slice(1 + offset[b], 1 + offset[b + 1])
        same[sl, sl] = True
        same[0, sl] = True
    groups = []
    group_of: dict[int, int] = {}
    for b, (_, _, nodes) in enumerate(blocks):
        for task in nodes:
            if len(task) > 1:
                for k in task:
                    group_of[int(offset[b] + k - 1)] = len(groups)
                groups.append([int(offset[b] + k - 1) for k in task])
    two_level = tuple(turbine_sorties(farm, t)[0] for t in farm.turbines)
    day = schedule(farm, two_level)
    flying = sum(min(row) for t in two_level for row in t.tour_s)
    print(
        f"two-level (stlmission farm): {sum(len(t.tasks) for t in two_level)} sorties, "
        f"tours {flying:.0f} s, makespan {day.makespan_s:.0f} s; every sortie within "
        f"{usable:.0f} s by construction"
    )
    for proxy in ("optimistic", "safe"):
        entry = np.where(same, big, np.inf)
        np.fill_diagonal(entry, np.inf)
        finite = np.where(np.isfinite(entry), entry, -np.inf)
        q = entry[:, 1:].min(axis=0) if proxy == "optimistic" else finite[:, 1:].max(axis=0)
        back = big[1:, 0].min() if proxy == "optimistic" else big[1:, 0].max()
        capacity = round(float(usable - back))
        scale = 1000
        ms = np.rint(big * scale).astype(np.int64)
        clients = [
            pyvrp.Client(
                1 + j, delivery=[int(q[j])], required=j not in group_of, group=group_of.get(j)
            )
            for j in range(n)
        ]
        depots = [pyvrp.Depot(0, service_duration=int(station.swap_s * scale))]
        vehicles = [pyvrp.VehicleType(len(farm.fleet), capacity=[capacity], reload_depots=[0])]
        data = pyvrp.ProblemData(
            [pyvrp.Location(0.0, 0.0) for _ in range(n + 1)],
            clients,
            depots,
            vehicles,
            [ms],
            [ms],
            [pyvrp.ClientGroup(g, required=True) for g in groups],
        )
        result = pyvrp.solve(data, MaxIterations(2000), seed=0, display=False)
        trips: list[list[int]] = []
        for route in result.best.routes():
            trip: list[int] = []
            for activity in route:
                if activity.is_depot() and trip:
                    trips.append(trip)
                    trip = []
                elif activity.is_client():
                    trip.append(activity.idx)
            if trip:
                trips.append(trip)
        true = [sum(big[a, b] for a, b in zip([0, *t], [*t, 0])) for t in trips]
        over = [d - usable for d in true if d > usable + 1e-9]
        print(
            f"multi-trip, {proxy} proxy: {len(trips)} trips, feasible for PyVRP "
            f"{result.best.is_feasible()}, tours {sum(true):.0f} s, "
            f"{len(over)} trips over the battery"
            + (f" (by up to {max(over):.0f} s)" if over else "")
            + f"; longest trip {max(true):.0f} s of {usable:.0f} s"
        )


if __name__ == "__main__":
    from stlmission.cli import single_threaded_blas

    single_threaded_blas()
    main(sys.argv[1] if len(sys.argv) > 1 else "missions/farms/nrel5mw_farm10.yaml")
