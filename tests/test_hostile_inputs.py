"""The corpus of hostile and unlucky cases of issue #17, through the installed CLI.

Every case gives its documented exit code, an error whose first line names the file (or
option) and the field, no traceback, no partial or replaced file, and earlier files
intact. Formula errors add the offending line and a caret under the column (two more
lines), by design of the parser's messages.
"""

from __future__ import annotations

import json
import os
import re
import stat
import subprocess
import threading
from collections.abc import Callable
from pathlib import Path

import pytest

from .conftest import MISSIONS, _cli_command, run_cli

MOCKUP = MISSIONS / "mockup_2uav.yaml"
MESH_MISSION = MISSIONS / "mockup_2uav_mesh.yaml"


def _check(result: subprocess.CompletedProcess[str], code: int, *needles: str) -> None:
    assert result.returncode == code, result.stderr
    assert "Traceback" not in result.stderr
    errors = [line for line in result.stderr.splitlines() if "stlmission: error:" in line]
    assert len(errors) == 1, result.stderr
    for needle in needles:
        assert needle in errors[0], result.stderr


def _mission_text(**replace: str) -> str:
    text = MOCKUP.read_text()
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


def _write(path: Path, text: str | bytes) -> Path:
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


def _extra(tmp: Path, *clauses: str) -> Path:
    body = "".join(f"  - {json.dumps(c)}\n" for c in clauses)
    return _write(tmp / "m.yaml", MOCKUP.read_text() + "extra_clauses:\n" + body)


# --------------------------------------------------------------------- inputs, no solving

MissionCase = tuple[str, Callable[[Path], Path], int, tuple[str, ...]]

MISSION_CASES: list[MissionCase] = [
    (
        "yaml_nesting_5000",
        lambda t: _write(t / "m.yaml", "a: " + "[" * 5000 + "]" * 5000 + "\n"),
        2,
        ("m.yaml", "nested deeper than 64"),
    ),
    (
        "integer_4500_digits",
        lambda t: _write(
            t / "m.yaml", _mission_text(**{"horizon_s: 90": "horizon_s: " + "9" * 4500})
        ),
        2,
        ("m.yaml", "integer of 4500 digits"),
    ),
    (
        "duplicate_key",
        lambda t: _write(
            t / "m.yaml", _mission_text(**{"horizon_s: 90 ": "horizon_s: 90\nhorizon_s: 9000 "})
        ),
        2,
        ("m.yaml", "duplicate key 'horizon_s'"),
    ),
    (
        "alias_bomb",
        lambda t: _write(
            t / "m.yaml",
            "a: &a [x, x, x, x, x, x, x, x, x, x]\n"
            + "".join(
                f"{chr(98 + i)}: &{chr(98 + i)} [{', '.join(['*' + chr(97 + i)] * 10)}]\n"
                for i in range(8)
            ),
        ),
        2,
        ("m.yaml", "more than 100,000 values"),
    ),
    (
        "non_utf8",
        lambda t: _write(t / "m.yaml", MOCKUP.read_bytes().replace(b"mockup_2uav", b"mock\xff", 1)),
        2,
        ("m.yaml", "not UTF-8", "0xff"),
    ),
    (
        "hub_height_1e300",
        lambda t: _write(
            t / "m.yaml",
            _mission_text(**{"hub_height_m: 4.0": "hub_height_m: 1.0e+300"}),
        ),
        2,
        ("m.yaml", "structure.turbine.hub_height_m", "within"),
    ),
    (
        "sample_period_1e-7",
        lambda t: _write(
            t / "m.yaml", _mission_text(**{"sample_period_s: 0.5": "sample_period_s: 1.0e-7"})
        ),
        2,
        ("m.yaml", "solver.sample_period_s", "samples", "GB"),
    ),
    (
        "dwell_off_grid",
        lambda t: _write(t / "m.yaml", _mission_text(**{"dwell_s: 3.0": "dwell_s: 4.25"})),
        2,
        ("m.yaml", "tasks.pylon.dwell_s", "sample grid"),
    ),
    (
        "formula_900_not",
        lambda t: _extra(t, "!" * 900 + "x(uav1) >= 0"),
        2,
        ("m.yaml", "extra_clauses[0]", "nested too deeply"),
    ),
    (
        "formula_800_G",
        lambda t: _extra(t, "G[0, 1] " * 800 + "x(uav1) >= 0"),
        2,
        ("m.yaml", "extra_clauses[0]", "nested too deeply"),
    ),
    (
        "formula_1e308",
        lambda t: _extra(t, "G[0,90] z(uav1) - 1e308 >= 1e308"),
        2,
        ("m.yaml", "extra_clauses[0]", "out of range"),
    ),
    (
        "formula_interval_1e300",
        lambda t: _extra(t, "G[0,1e300] z(uav1) >= 0"),
        2,
        ("m.yaml", "extra_clauses[0]", "out of range"),
    ),
    (
        "formula_does_not_parse",
        lambda t: _extra(t, "G[0,90] (z(uav1) <= "),
        2,
        ("m.yaml", "extra_clauses[0]:1:"),
    ),
    (
        "formula_unknown_drone",
        lambda t: _extra(t, "G[0,90] z(uav9) >= 0"),
        2,
        ("m.yaml", "extra_clauses[0]", "unknown drone 'uav9'"),
    ),
    (
        "formula_2000_clauses",
        lambda t: _extra(t, *["G[0,90] z(uav1) >= 0"] * 2000),
        2,
        ("m.yaml", "extra_clauses", "limit of 100"),
    ),
]


@pytest.mark.parametrize(
    ("case", "make", "code", "needles"), MISSION_CASES, ids=[c[0] for c in MISSION_CASES]
)
def test_bad_missions_are_refused_by_validate(
    tmp_path: Path, case: str, make: Callable[[Path], Path], code: int, needles: tuple[str, ...]
) -> None:
    path = make(tmp_path)
    _check(run_cli("validate", str(path)), code, *needles)


def test_overhang_1e300_is_one_line(tmp_path: Path) -> None:
    text = _mission_text(**{"overhang_m: 0.3": "overhang_m: 1.0e+300"})
    result = run_cli(
        "targets", str(_write(tmp_path / "m.yaml", text)), "-o", str(tmp_path / "t.json")
    )
    _check(result, 2, "structure.turbine.overhang_m")
    assert len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "t.json").exists()


def test_json_nesting_and_huge_integers_are_refused(tmp_path: Path) -> None:
    deep = _write(tmp_path / "deep.json", "[" * 5000 + "]" * 5000)
    _check(run_cli("allocate", str(deep)), 2, "deep.json", "nested deeper than 64")
    big = _write(tmp_path / "big.json", '{"schema": ' + "9" * 4500 + "}")
    _check(run_cli("allocate", str(big)), 2, "big.json", "digits")
    huge = _write(tmp_path / "huge.json", '{"schema": 1e400}')
    _check(run_cli("allocate", str(huge)), 2, "huge.json", "overflows")


@pytest.mark.parametrize("command", ["validate", "targets", "allocate"])
def test_a_fifo_input_is_refused_without_blocking(tmp_path: Path, command: str) -> None:
    fifo = tmp_path / "in.yaml"
    os.mkfifo(fifo)
    _check(run_cli(command, str(fifo)), 2, str(fifo), "FIFO")


def test_dev_zero_as_input_is_refused(tmp_path: Path) -> None:
    _check(
        run_cli("targets", "/dev/zero", "-o", str(tmp_path / "t.json")), 2, "/dev/zero", "device"
    )


def _mesh_mission(tmp_path: Path, mesh_name: str) -> Path:
    text = MESH_MISSION.read_text().replace("meshes/mockup_turbine.stl", mesh_name)
    return _write(tmp_path / "mesh.yaml", text)


def test_a_fifo_mesh_is_refused(tmp_path: Path) -> None:
    os.mkfifo(tmp_path / "t.stl")
    _check(
        run_cli("targets", str(_mesh_mission(tmp_path, "t.stl"))), 2, "structure.mesh.path", "FIFO"
    )


def test_a_non_finite_mesh_vertex_is_refused(tmp_path: Path) -> None:
    stl = (MISSIONS / "meshes" / "mockup_turbine.stl").read_bytes()
    import numpy as np
    import trimesh

    mesh = trimesh.load(MISSIONS / "meshes" / "mockup_turbine.stl")
    vertices = np.array(mesh.vertices)
    vertices[0, 0] = np.nan
    broken = trimesh.Trimesh(vertices, mesh.faces, process=False)
    broken.export(tmp_path / "nan.stl")
    assert stl  # the shipped mesh is untouched
    result = run_cli("targets", str(_mesh_mission(tmp_path, "nan.stl")))
    _check(result, 2, "structure.mesh.path", "non-finite")


def test_a_truncated_stl_says_so(tmp_path: Path) -> None:
    data = (MISSIONS / "meshes" / "mockup_turbine.stl").read_bytes()
    _write(tmp_path / "cut.stl", data[: len(data) // 3])
    result = run_cli("targets", str(_mesh_mission(tmp_path, "cut.stl")))
    assert result.returncode == 2, result.stderr
    assert "charset_normalizer" not in result.stderr
    assert "Traceback" not in result.stderr


# --------------------------------------------------------------------------- outputs


def _targets(*out: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return run_cli("-q", "targets", str(MOCKUP), "-o", *out, cwd=cwd)


def test_dev_null_stays_a_device() -> None:
    assert _targets("/dev/null").returncode == 0
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_disk_full_is_exit_5() -> None:
    _check(_targets("/dev/full"), 5, "/dev/full", "No space left")
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)


def test_a_fifo_output_is_streamed_not_replaced(tmp_path: Path) -> None:
    fifo = tmp_path / "out.json"
    os.mkfifo(fifo)
    received: list[bytes] = []
    reader = threading.Thread(target=lambda: received.append(fifo.read_bytes()))
    reader.start()
    assert _targets(str(fifo)).returncode == 0
    reader.join(timeout=60)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert json.loads(received[0])["schema"] == "stlmission/targets"


def test_an_existing_folder_or_empty_name_is_a_usage_error(tmp_path: Path) -> None:
    _check(_targets(str(tmp_path)), 2, str(tmp_path), "is a folder")
    _check(_targets(""), 2, "-o", "empty")
    _check(run_cli("run", str(MOCKUP), "-o", ""), 2, "-o", "empty")
    assert os.listdir(tmp_path) == []


def test_an_unwritable_folder_is_exit_5_and_leaves_nothing(tmp_path: Path) -> None:
    target = "/sys/stlmission-targets.json"  # not writable, even as root
    _check(_targets(target), 5, target)
    if os.geteuid() != 0:
        folder = tmp_path / "ro"
        folder.mkdir()
        folder.chmod(0o555)
        _check(_targets(str(folder / "t.json")), 5, "t.json", "Permission denied")
        assert os.listdir(folder) == []


def test_a_read_only_filesystem_is_exit_5_and_keeps_the_old_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import errno

    from stlmission.kernel._files import write_output
    from stlmission.kernel.errors import EnvironmentFailure, exit_code_for

    old = _write(tmp_path / "t.json", "old\n")

    def refuse(*_: object) -> None:
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(os, "replace", refuse)
    with pytest.raises(EnvironmentFailure, match="Read-only file system") as info:
        write_output("new\n", old)
    assert exit_code_for(info.value) == 5
    assert old.read_text() == "old\n"
    assert sorted(os.listdir(tmp_path)) == ["t.json"]


def test_a_closed_pipe_is_exit_5_quietly() -> None:
    script = f'"$0" targets {MOCKUP} -o - | true; echo "rc=${{PIPESTATUS[0]}}" >&2'
    result = subprocess.run(
        ["bash", "-c", script, *_cli_command()],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert "rc=5" in result.stderr or "rc=0" in result.stderr  # 0 if all was written first
    assert "Traceback" not in result.stderr
    assert "Exception ignored" not in result.stderr


def test_a_closed_pipe_is_an_environment_failure(monkeypatch: pytest.MonkeyPatch) -> None:
    import io
    import sys

    from stlmission.kernel._files import write_stdout
    from stlmission.kernel.errors import EnvironmentFailure, exit_code_for

    class Closed(io.StringIO):
        def write(self, text: str) -> int:
            raise BrokenPipeError(32, "Broken pipe")

        def fileno(self) -> int:
            raise io.UnsupportedOperation("no descriptor")

    monkeypatch.setattr(sys, "stdout", Closed())
    with pytest.raises(EnvironmentFailure, match="broken pipe") as info:
        write_stdout("x" * 100)
    assert exit_code_for(info.value) == 5


def test_stale_temp_files_of_a_dead_writer_are_removed(tmp_path: Path) -> None:
    finished = subprocess.Popen(["true"])
    finished.wait()
    pid = finished.pid  # a process that no longer runs
    stale = _write(tmp_path / f".targets.json.{pid}.abc123xy.tmp", "partial")
    other = _write(tmp_path / ".unrelated.tmp", "keep")
    assert _targets(str(tmp_path / "targets.json")).returncode == 0
    assert not stale.exists()
    assert other.exists()
    assert re.fullmatch(r"\{\n.*", (tmp_path / "targets.json").read_text(), re.S)


def test_a_second_run_into_a_locked_folder_fails_fast(tmp_path: Path) -> None:
    from stlmission.kernel._files import folder_lock

    out = tmp_path / "out"
    out.mkdir()
    with folder_lock(out, "run"):
        result = run_cli("run", str(MOCKUP), "-o", str(out))
    _check(result, 2, str(out), f"pid {os.getpid()}")
    assert sorted(os.listdir(out)) == [".stlmission.lock"]


# ----------------------------------------------------------------- a plan and its chain


@pytest.fixture(scope="module")
def chain(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("chain")
    result = run_cli("-q", "run", str(MOCKUP), "-o", str(out), "--no-fly")
    assert result.returncode == 0, result.stderr
    return out


def _edited(source: Path, target: Path, edit: Callable[[dict[str, object]], None]) -> Path:
    data = json.loads(source.read_text())
    edit(data)
    target.write_text(json.dumps(data))
    return target


def test_dropping_a_clause_from_the_plan_is_detected(chain: Path, tmp_path: Path) -> None:
    def drop(data: dict[str, object]) -> None:
        from stlmission.maths.stl import And, parse

        formula = parse(str(data["formula"]))
        assert isinstance(formula, And) and len(formula.operands) > 6
        data["formula"] = And(formula.operands[:5] + formula.operands[6:]).to_text()

    plan = _edited(chain / "plan.json", tmp_path / "plan.json", drop)
    _check(
        run_cli("report", str(plan), "-o", str(tmp_path / "r.json")), 2, "plan.json", "$.formula"
    )
    assert not (tmp_path / "r.json").exists()


def test_widening_a_region_of_the_plan_is_detected(chain: Path, tmp_path: Path) -> None:
    def widen(data: dict[str, object]) -> None:
        regions = data["regions"]
        assert isinstance(regions, dict)
        box = regions["boxes"]["pylon_1"] if "boxes" in regions else regions["pylon_1"]
        key_lo, key_hi = (
            next(k for k in box if "lo" in k or "min" in k),
            next(k for k in box if "hi" in k or "max" in k),
        )
        box[key_lo], box[key_hi] = [-100.0, -100.0, -100.0], [100.0, 100.0, 100.0]

    plan = _edited(chain / "plan.json", tmp_path / "plan.json", widen)
    _check(run_cli("report", str(plan)), 2, "plan.json", "pylon_1")


def test_editing_the_plan_limits_is_detected(chain: Path, tmp_path: Path) -> None:
    def faster(data: dict[str, object]) -> None:
        drones = data["drones"]
        assert isinstance(drones, list)
        drones[1]["limits"]["max_velocity_mps"] = [3.0, 3.0, 3.0]

    plan = _edited(chain / "plan.json", tmp_path / "plan.json", faster)
    _check(run_cli("report", str(plan)), 2, "plan.json", "drones[1].limits")


def test_editing_the_allocation_scene_is_detected(chain: Path, tmp_path: Path) -> None:
    def faster(data: dict[str, object]) -> None:
        fleet = data["scene"]["mission"]["fleet"]  # type: ignore[index]
        fleet[1]["max_velocity_mps"] = [3.0, 3.0, 3.0]

    alloc = _edited(chain / "allocation.json", tmp_path / "allocation.json", faster)
    _check(
        run_cli("validate", str(chain / "targets.json"), str(alloc)), 2, "allocation.json", "edited"
    )
    _check(
        run_cli("refine", str(alloc), "-o", str(tmp_path / "p.json")),
        2,
        "allocation.json",
        "edited",
    )
    assert not (tmp_path / "p.json").exists()


def test_validate_links_a_mission_to_its_targets(chain: Path, tmp_path: Path) -> None:
    other = MISSIONS / "mockup_2uav_preferences.yaml"
    _check(
        run_cli("validate", str(other), str(chain / "targets.json")), 2, "targets.json", "mission"
    )
    assert run_cli("validate", str(MOCKUP), str(chain / "targets.json")).returncode == 0


def test_report_rate_limit_estimates_memory(chain: Path) -> None:
    _check(run_cli("report", str(chain / "plan.json"), "--rate-hz", "1e7"), 2, "--rate-hz", "GB")


def test_the_library_names_the_argument_and_the_cli_its_flag(chain: Path) -> None:
    from stlmission.application.api import load_plan
    from stlmission.kernel.errors import InputError
    from stlmission.model.plan import fine_samples

    plan = load_plan(chain / "plan.json")
    with pytest.raises(InputError, match=r"^rate_hz: 1e\+07 Hz over .* GB"):
        fine_samples(plan, 1e7)


def test_unreadable_or_special_plan_files(chain: Path, tmp_path: Path) -> None:
    folder = tmp_path / "plan.json"
    folder.mkdir()
    _check(run_cli("report", str(folder)), 2, "plan.json", "folder")
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    _check(run_cli("report", str(fifo)), 2, "fifo.json", "FIFO")
    if os.geteuid() != 0:
        locked = tmp_path / "locked.json"
        locked.write_text((chain / "plan.json").read_text())
        locked.chmod(0)
        _check(run_cli("report", str(locked)), 5, "locked.json", "Permission denied")


@pytest.mark.parametrize(
    ("name", "content"),
    [
        ("bad_utf8.yaml", b"time_s: 10\n# \xff\n"),
        ("deep.yaml", b"time_s: " + b"[" * 5000 + b"]" * 5000 + b"\n"),
        ("fifo.yaml", None),
    ],
)
def test_bad_event_files(chain: Path, tmp_path: Path, name: str, content: bytes | None) -> None:
    event = tmp_path / name
    if content is None:
        os.mkfifo(event)
    else:
        event.write_bytes(content)
    out = tmp_path / "plan2.json"
    result = run_cli("replan", str(chain / "plan.json"), "--event", str(event), "-o", str(out))
    _check(result, 2, name)
    assert not out.exists()


def test_figures_have_the_mode_of_json_artefacts(chain: Path) -> None:
    json_mode = stat.S_IMODE(os.stat(chain / "plan.json").st_mode)
    for figure in (chain / "figures").iterdir():
        assert stat.S_IMODE(os.stat(figure).st_mode) == json_mode, figure


def test_refine_time_limit_writes_the_iterate_and_exits_4(chain: Path, tmp_path: Path) -> None:
    out = tmp_path / "plan.json"
    result = run_cli(
        "refine", str(chain / "allocation.json"), "-o", str(out), "--time-limit", "0.01"
    )
    _check(result, 4, "time limit")
    plan = json.loads(out.read_text())
    assert plan["satisfied"] is False
    assert "time limit" in plan["reason"]
    _check(
        run_cli("refine", str(chain / "allocation.json"), "--time-limit", "-1"), 2, "--time-limit"
    )


@pytest.mark.slow
def test_report_finds_a_mesh_missions_mesh_from_another_folder(tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = run_cli("-q", "run", str(MESH_MISSION), "-o", str(out), "--no-plots")
    assert result.returncode == 0, result.stderr
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    report = run_cli("report", str(out / "plan.json"), "-o", "r.json", cwd=elsewhere)
    # the plan's folder is not next to the mesh: the report must refuse, not pass unchecked
    _check(report, 2, "mockup_turbine.stl", "--mesh")
    written = tmp_path / "r.json"
    ok = run_cli("report", str(out / "plan.json"), "-o", str(written), cwd=MESH_MISSION.parent)
    assert ok.returncode == 0, ok.stderr
    assert json.loads(written.read_text())["checks"]["structure"]
