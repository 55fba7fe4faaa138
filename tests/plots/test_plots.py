"""Figures: the expected artists, and valid image files of a fixed pixel size."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from stlmission import plots
from stlmission.geometry import extract_scene
from stlmission.model.mission_parsing import load_mission
from tests.conftest import MISSIONS
from tests.report.handmade import box_mesh, handmade_plan


@pytest.fixture(scope="module")
def plan():  # type: ignore[no-untyped-def]
    return handmade_plan()


def _gids(fig, prefix: str) -> list[str]:  # type: ignore[no-untyped-def]
    found = fig.findobj(lambda a: (a.get_gid() or "").startswith(prefix))
    return sorted(a.get_gid() for a in found)


def test_trajectory_views_have_one_line_per_drone(plan) -> None:  # type: ignore[no-untyped-def]
    fig = plots.trajectory_figure(plan, box_mesh())
    assert _gids(fig, "trajectory:") == ["trajectory:uav1", "trajectory:uav2"]
    views = plots.views_figure(plan, box_mesh())
    assert len(views.axes) == 3
    for ax in views.axes:
        assert sorted(line.get_gid() for line in ax.lines if line.get_gid()) == [
            "trajectory:uav1",
            "trajectory:uav2",
        ]
        assert ax.get_xlabel().endswith("(m)")


def test_gantt_has_one_bar_per_window(plan) -> None:  # type: ignore[no-untyped-def]
    fig = plots.gantt_figure(plan)
    assert _gids(fig, "task:") == sorted(f"task:{w.task}" for w in plan.windows)
    (ax,) = fig.axes
    assert [t.get_text() for t in ax.get_yticklabels()] == ["uav1", "uav2"]
    deadline = [a for a in [*ax.lines, *ax.texts] if a.get_gid() == "deadline"]
    assert deadline, "the horizon is marked"
    assert any("20" in a.get_text() for a in ax.texts if a.get_gid() == "deadline")


def test_robustness_has_a_line_per_clause_and_reference_lines(plan) -> None:  # type: ignore[no-untyped-def]
    fig = plots.robustness_figure(plan)
    assert len(_gids(fig, "clause:")) == 7
    for ax in fig.axes:
        levels = {line.get_ydata()[0] for line in ax.lines if line.get_gid() is None}
        assert {0.0, plan.threshold} <= levels


def test_dynamics_has_axes_and_limits_per_drone(plan) -> None:  # type: ignore[no-untyped-def]
    fig = plots.dynamics_figure(plan, rate_hz=50)
    assert len(fig.axes) == 4
    assert fig.axes[0].get_ylabel() == "|v| (m/s)"
    assert len(fig.axes[0].lines) == 6  # |v_x|, |v_y|, |v_z| and their three limits


def test_make_figures_writes_png_of_fixed_size(plan, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    from matplotlib.image import imread

    files = plots.make_figures(plan, tmp_path, "png", mesh=box_mesh())
    assert [f.name for f in files] == [
        "trajectories_3d.png",
        "trajectories_views.png",
        "robustness.png",
        "gantt.png",
        "dynamics.png",
    ]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f.name for f in files)
    image = imread(files[3])
    assert image.shape[:2] == (round((1.6 + 0.7 * 2) * plots.DPI), 11 * plots.DPI)
    assert imread(files[0]).shape[:2] == (7 * plots.DPI, 8 * plots.DPI)


def test_svg_is_deterministic_and_failure_leaves_nothing(plan, tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    first = (
        plots.make_figures(plan, tmp_path / "a", "svg") if (tmp_path / "a").mkdir() is None else []
    )
    second = (
        plots.make_figures(plan, tmp_path / "b", "svg") if (tmp_path / "b").mkdir() is None else []
    )
    assert [f.read_bytes() for f in first] == [f.read_bytes() for f in second]

    def broken(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise RuntimeError("boom")

    monkeypatch.setattr(plots, "dynamics_figure", broken)
    (tmp_path / "c").mkdir()
    with pytest.raises(RuntimeError):
        plots.make_figures(plan, tmp_path / "c")
    assert list((tmp_path / "c").iterdir()) == []


def test_plot_cli(cli, plan, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    from stlmission.kernel.artefacts import make_document, make_provenance, write_document

    path = tmp_path / "plan.json"
    write_document(make_document("plan", plan.to_dict(), make_provenance("refine")), path)
    out = tmp_path / "figures"
    result = cli("plot", str(path), "-o", str(out), "--format", "pdf")
    assert result.returncode == 0, result.stderr
    assert sorted(p.suffix for p in out.iterdir()) == [".pdf"] * 5
    assert all(p.read_bytes().startswith(b"%PDF") for p in out.iterdir())


def test_every_view_names_the_tasks(plan) -> None:  # type: ignore[no-untyped-def]
    """A task of the Gantt chart can be found on every drawing by its name."""
    scene = extract_scene(load_mission(MISSIONS / "mockup_2uav.yaml"))
    tasks = dataclasses.replace(plan.scene, pylons=scene.pylons, scans=scene.scans)
    plan = dataclasses.replace(plan, scene=tasks)
    names = sorted(f"label:{t}" for t in plan.scene.task_names)
    assert names
    assert _gids(plots.trajectory_figure(plan, box_mesh()), "label:") == names
    views = plots.views_figure(plan, box_mesh())
    for ax in views.axes:
        assert sorted(a.get_gid() for a in ax.texts if a.get_gid()) == names


def test_time_axes_end_with_the_mission_and_mark_the_deadline(plan) -> None:  # type: ignore[no-untyped-def]
    end = plots.mission_end_s(plan)
    horizon = plan.scene.mission.horizon_s
    for fig in (
        plots.gantt_figure(plan),
        plots.robustness_figure(plan),
        plots.dynamics_figure(plan),
    ):
        for ax in fig.axes:
            right = ax.get_xlim()[1]
            marks = [a for a in [*ax.lines, *ax.texts] if a.get_gid() == "deadline"]
            assert len(marks) == 1
            if end < 0.8 * horizon:
                assert right == pytest.approx(1.08 * end)
            else:
                assert right == pytest.approx(1.03 * horizon)
