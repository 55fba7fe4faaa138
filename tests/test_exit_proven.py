"""Exit 3 only when proven (#30): a too-short horizon is exit 3 when a bound or the MILP
proves it, exit 4 naming what is needed when only the initial guess failed."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from tests.conftest import run_cli

ROOT = Path(__file__).resolve().parents[1]


def _mockup(tmp_path: Path, horizon_s: float) -> Path:
    data = yaml.safe_load((ROOT / "missions" / "mockup_2uav.yaml").read_text())
    data["horizon_s"] = horizon_s
    data["solver"]["allocation_time_limit_s"] = 30
    path = tmp_path / f"h{horizon_s:g}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_a_failed_initial_guess_is_exit_4_naming_what_is_needed(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Only the initial-guess LP fails (forced here): not a proof, so not exit 3."""
    import stlmission
    import stlmission.allocation.guess as guess
    from stlmission.kernel.errors import UnsatisfiedError, exit_code_for

    def fails(*args: object, **kwargs: object) -> None:
        raise guess.GuessInfeasible("the regions required at t = 30 s do not intersect")

    # allocate() calls the name stlmission.allocation imported, so that is the one to patch.
    monkeypatch.setattr(stlmission.allocation, "solve_guess", fails)
    scene = stlmission.extract_scene(stlmission.load_mission(ROOT / "missions/mockup_2uav.yaml"))
    with pytest.raises(UnsatisfiedError) as caught:
        stlmission.allocate(scene)
    text = str(caught.value)
    assert "even stretched x1.75 (the regions required at t = 30 s" in text
    assert "not proven impossible" in text and "any allocation takes at least" in text
    assert "lengthen horizon_s beyond" in text
    assert exit_code_for(caught.value) == 4


def test_a_horizon_the_milp_proves_too_short_is_exit_3(tmp_path: Path) -> None:
    """Lower bound 23 s, the heuristic's tours 36 s: at 30 s the MILP proves it."""
    out = tmp_path / "o"
    proc = run_cli("run", str(_mockup(tmp_path, 30.0)), "-o", str(out), "--no-plots")
    assert proc.returncode == 3, proc.stderr
    assert "proved by the MILP" in proc.stderr and "horizon_s" in proc.stderr
    assert not (out / "allocation.json").exists()
