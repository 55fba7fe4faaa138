"""The farm end to end through the installed CLI: certified, re-checked by validate,
exported per sortie, and the same bytes whatever the number of processes."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from stlmission.farm.parsing import load_farm
from stlmission.pipeline import load_plan

TINY = Path(__file__).with_name("tiny_farm.yaml")


def test_tiny_farm_end_to_end_and_deterministic(cli: Any, tmp_path: Path) -> None:
    one, two = tmp_path / "one", tmp_path / "two"
    done = cli("farm", str(TINY), "-o", str(one), "--jobs", "1", "--no-plots")
    assert done.returncode == 0, done.stderr
    done = cli("farm", str(TINY), "-o", str(two), "--jobs", "2")
    assert done.returncode == 0, done.stderr
    assert "[farm] sortie" in done.stderr and "[4/4]" in done.stderr
    assert (one / "farm_plan.json").read_bytes() == (two / "farm_plan.json").read_bytes()
    assert (two / "figures" / "gantt.png").stat().st_size > 0
    assert (two / "figures" / "map.png").stat().st_size > 0

    body = json.loads((two / "farm_plan.json").read_text())
    assert body["schema"] == "stlmission/farm_plan"
    assert body["certificate"]["within_margin"] is True
    farm = load_farm(TINY)
    usable = {d.name: d.battery.usable_s for d in farm.fleet}
    for sortie in body["sorties"]:
        # The battery, from the sortie's own plan: every drone is back on its pad for
        # good (within the home box) before its usable battery is spent.
        _, plan = load_plan(str(two / sortie["plan"]))
        wp = plan.drones[0].waypoints
        assert wp.end_time_s == sortie["duration_s"] <= usable[sortie["drone"]]
        pad = np.asarray(farm.pad_of(next(d for d in farm.fleet if d.name == sortie["drone"])))
        last = np.asarray(wp.evaluate(np.array([wp.end_time_s])).p)[0]
        assert np.abs(last - pad).max() <= 1.0 + 1e-6
        assert sortie["within_margin"]
    assert {c["kind"] for c in body["certificate"]["clauses"]} >= {"battery", "crews", "window"}

    done = cli("validate", str(TINY), str(two / "farm_plan.json"))
    assert done.returncode == 0, done.stderr
    assert f"{len(body['sorties'])} sorties' plans and reports checked" in done.stderr
    first = body["sorties"][0]
    done = cli("export", str(two / first["plan"]), "--format", "csv", "-o", str(tmp_path / "csv"))
    assert done.returncode == 0, done.stderr
    assert any((tmp_path / "csv").iterdir())

    # The rest of the day after d2 is lost 20 s into its first sortie: what flew is
    # kept byte for byte, d2's sortie in the air is flown again by d1, nothing after.
    lost = next(s for s in body["sorties"] if s["drone"] == "d2")
    at = lost["start_s"] + 20
    event = tmp_path / "lost.yaml"
    event.write_text(
        f'time: "{at // 3600:02.0f}:{at % 3600 // 60:02.0f}:{at % 60:02.0f}"\nlost_drone: d2\n'
    )
    three = tmp_path / "three"
    done = cli(
        "farm",
        str(TINY),
        "-o",
        str(three),
        "--after",
        str(two / "farm_plan.json"),
        "--event",
        str(event),
        "--no-plots",
    )
    assert done.returncode == 0, done.stderr
    again = json.loads((three / "farm_plan.json").read_text())
    assert (
        lost["name"] in again["replan"]["void"] and lost["name"] in again["replan"]["planned_again"]
    )
    for sortie in again["sorties"]:
        if sortie["name"] in again["replan"]["kept"]:
            assert sortie["start_s"] < at
            old = two / sortie["plan"]
            assert (three / sortie["plan"]).read_bytes() == old.read_bytes()
        else:
            assert sortie["drone"] == "d1" and sortie["start_s"] >= at
    assert again["certificate"]["within_margin"] is True
    done = cli("validate", str(TINY), str(two / "farm_plan.json"), str(three / "farm_plan.json"))
    assert done.returncode == 0, done.stderr
