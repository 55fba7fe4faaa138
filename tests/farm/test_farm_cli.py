"""The farm end to end through the installed CLI: certified, re-checked by validate
(which refuses an edited farm plan), exported per sortie, the same bytes whatever the
number of processes, and the rest of the day after a lost drone."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from stlmission.application.api import load_plan
from stlmission.kernel.artefacts import canonical_sha256
from stlmission.model.farm_parsing import load_farm
from tests.conftest import run_cli

TINY = Path(__file__).with_name("tiny_farm.yaml")


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny farm planned once with two processes."""
    out = tmp_path_factory.mktemp("farm") / "two"
    done = run_cli("farm", str(TINY), "-o", str(out), "--jobs", "2")
    assert done.returncode == 0, done.stderr
    assert "[farm] sortie" in done.stderr and "[4/4]" in done.stderr
    return out


def _edited(planned: Path, tmp_path: Path, edit: Any) -> Path:
    """A copy of the planned folder whose farm_plan.json ``edit`` changed."""
    copy = tmp_path / "edited"
    shutil.copytree(planned, copy)
    body = json.loads((copy / "farm_plan.json").read_text())
    edit(body)
    (copy / "farm_plan.json").write_text(json.dumps(body))
    return copy / "farm_plan.json"


def test_the_same_bytes_with_one_process(cli: Any, planned: Path, tmp_path: Path) -> None:
    one = tmp_path / "one"
    done = cli("farm", str(TINY), "-o", str(one), "--jobs", "1", "--no-plots")
    assert done.returncode == 0, done.stderr
    assert (one / "farm_plan.json").read_bytes() == (planned / "farm_plan.json").read_bytes()
    assert not (one / "figures").exists()


def test_every_sortie_certified_within_its_battery(cli: Any, planned: Path, tmp_path: Path) -> None:
    assert (planned / "figures" / "gantt.png").stat().st_size > 0
    assert (planned / "figures" / "map.png").stat().st_size > 0
    body = json.loads((planned / "farm_plan.json").read_text())
    assert body["schema"] == "stlmission/farm_plan"
    assert body["certificate"]["within_margin"] is True
    farm = load_farm(TINY)
    usable = {d.name: d.battery.usable_s for d in farm.fleet}
    for sortie in body["sorties"]:
        # The battery, from the sortie's own plan: back on its pad for good (within the
        # home box) before its usable battery is spent ...
        plan = load_plan(planned / sortie["plan"])
        wp = plan.drones[0].waypoints
        assert wp.end_time_s == sortie["duration_s"] <= usable[sortie["drone"]]
        pad = np.asarray(farm.pad_of(next(d for d in farm.fleet if d.name == sortie["drone"])))
        last = np.asarray(wp.evaluate(np.array([wp.end_time_s])).p)[0]
        assert np.abs(last - pad).max() <= 1.0 + 1e-6
        assert sortie["within_margin"]
        # ... and the sortie's certificate holds the endurance clause of main's missions
        # (usable battery as endurance_s) and its independent airborne measurement.
        report = json.loads((planned / sortie["report"]).read_text())
        clause = next(c for c in report["clauses"] if c["kind"] == "endurance")
        assert clause["drone"] == sortie["drone"] and clause["satisfied"]
        (airborne,) = report["checks"]["endurance"]
        assert airborne["endurance_s"] == usable[sortie["drone"]] and airborne["passed"]
    assert {c["kind"] for c in body["certificate"]["clauses"]} >= {"battery", "crews", "window"}

    done = cli("validate", str(TINY), str(planned / "farm_plan.json"))
    assert done.returncode == 0, done.stderr
    assert f"{len(body['sorties'])} sorties' plans and reports checked" in done.stderr
    assert "farm clauses re-derived, within margin" in done.stderr
    first = body["sorties"][0]
    out = tmp_path / "csv"
    done = cli("export", str(planned / first["plan"]), "--format", "csv", "-o", str(out))
    assert done.returncode == 0, done.stderr
    assert any(out.iterdir())


def test_validate_refuses_overlapping_sorties_at_one_turbine(
    cli: Any, planned: Path, tmp_path: Path
) -> None:
    gaps = []

    def overlap(body: dict[str, Any]) -> None:
        by_turbine: dict[str, list[dict[str, Any]]] = {}
        for s in body["sorties"]:
            by_turbine.setdefault(s["turbine"], []).append(s)
        first, second = next(v for v in by_turbine.values() if len(v) > 1)[:2]
        shift = first["start_s"] + 5 - second["start_s"]
        second["start_s"] += shift
        second["end_s"] += shift
        gaps.append(5 - first["duration_s"])

    edited = _edited(planned, tmp_path, overlap)
    done = cli("validate", str(edited))
    assert done.returncode == 2, done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert "$.certificate.clauses:" in line and "Traceback" not in line
    assert f"re-derived {gaps[0]:.4g} s (fails), the file says" in line


def test_validate_refuses_a_battery_overrun(cli: Any, planned: Path, tmp_path: Path) -> None:
    def overrun(body: dict[str, Any]) -> None:
        sortie = body["sorties"][0]
        drone = next(d for d in body["farm"]["fleet"] if d["name"] == sortie["drone"])
        sortie["duration_s"] = drone["battery"]["endurance_s"]  # beyond endurance - reserve
        sortie["end_s"] = sortie["start_s"] + sortie["duration_s"]

    edited = _edited(planned, tmp_path, overrun)
    done = cli("validate", str(edited))
    assert done.returncode == 2, done.stderr
    assert "$.certificate.clauses: battery(" in done.stderr
    assert "(fails), the file says" in done.stderr

    def smaller_battery(body: dict[str, Any]) -> None:
        # The battery edited in the embedded farm and its provenance hash made to match:
        # the sorties' slots no longer fit it.
        for d in body["farm"]["fleet"]:
            d["battery"]["endurance_s"] = 30.0
        body["provenance"]["inputs"]["farm"] = canonical_sha256(body["farm"])

    edited = _edited(planned, tmp_path / "b", smaller_battery)
    done = cli("validate", str(edited))
    assert done.returncode == 2, done.stderr
    assert "battery(" in done.stderr and "(fails)" in done.stderr


def test_the_rest_of_the_day_after_a_lost_drone(cli: Any, planned: Path, tmp_path: Path) -> None:
    # d2 is lost 20 s into its first sortie: what flew is kept byte for byte, d2's sortie
    # in the air is flown again by d1, nothing after the event.
    body = json.loads((planned / "farm_plan.json").read_text())
    lost = next(s for s in body["sorties"] if s["drone"] == "d2")
    at = lost["start_s"] + 20
    event = tmp_path / "lost.yaml"
    event.write_text(
        f'time: "{at // 3600:02.0f}:{at % 3600 // 60:02.0f}:{at % 60:02.0f}"\nlost_drone: d2\n'
    )
    three = tmp_path / "three"
    after = str(planned / "farm_plan.json")
    done = cli(
        "farm", str(TINY), "-o", str(three), "--after", after, "--event", str(event), "--no-plots"
    )
    assert done.returncode == 0, done.stderr
    again = json.loads((three / "farm_plan.json").read_text())
    replan = again["replan"]
    assert lost["name"] in replan["void"] and lost["name"] in replan["planned_again"]
    for sortie in again["sorties"]:
        if sortie["name"] in replan["kept"]:
            assert sortie["start_s"] < at
            assert (three / sortie["plan"]).read_bytes() == (planned / sortie["plan"]).read_bytes()
        else:
            assert sortie["drone"] == "d1" and sortie["start_s"] >= at
    assert again["certificate"]["within_margin"] is True
    done = cli("validate", str(TINY), after, str(three / "farm_plan.json"))
    assert done.returncode == 0, done.stderr
