"""Record the artefacts of every shipped mission and scenario, and compare two recordings.

A reorganisation of the code must not change what it writes. ``record`` runs, with the
package found at ``--source`` (default: this checkout), ``stlmission run`` of every mission in
``missions/``, ``simulate`` of every scenario in ``scenarios/`` against its mission's plan,
``fly`` of the mock-up plan (crazyflie) and ``export`` (csv and qgc) of the mock-up and
nrel5mw_3uav plans, with each command's exit code in ``exit_codes.json``.
``compare`` then says whether two recordings are byte-identical, ignoring only what is
expected to differ between runs: ``timings`` objects, the library and package versions of
``provenance``, and the lock file of an output folder.

Examples
--------
    python scripts/artefact_identity.py record /tmp/golden --source /path/to/old/checkout
    python scripts/artefact_identity.py record /tmp/now --skip iea15_mesh_4uav
    python scripts/artefact_identity.py compare /tmp/golden /tmp/now
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FLY_MISSION = "mockup_2uav"
EXPORT_MISSIONS = ("mockup_2uav", "nrel5mw_3uav")
ORIGIN = "47.39,8.54,488"
#: Keys whose values are measurements of this run, not results: dropped before comparing.
VOLATILE_KEYS = frozenset({"timings"})
#: Keys of a ``provenance`` object that name versions of the software that ran.
VOLATILE_PROVENANCE_KEYS = frozenset({"libraries", "package_version"})
IGNORED_FILES = frozenset({".stlmission.lock"})


def _cli(source: Path, args: list[str], codes: dict[str, int], name: str) -> None:
    env = dict(os.environ, PYTHONPATH=str(source))
    done = subprocess.run(
        [sys.executable, "-m", "stlmission", "-q", *args],
        env=env,
        cwd=source,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        check=False,
    )
    codes[name] = done.returncode
    if done.returncode not in (0, 4):
        print(f"{name}: exit {done.returncode}: {done.stderr.strip()[-400:]}", file=sys.stderr)


def record(out: Path, source: Path, skip: set[str], only: set[str]) -> None:
    """Run every shipped mission, scenario, fly and export into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    codes: dict[str, int] = {}
    missions = sorted(p.stem for p in (source / "missions").glob("*.yaml"))
    for mission in missions:
        if mission in skip or (only and mission not in only):
            continue
        run_dir = out / "run" / mission
        _cli(
            source, ["run", f"missions/{mission}.yaml", "-o", str(run_dir)], codes, f"run/{mission}"
        )
        plan = run_dir / "plan.json"
        scenario_dir = source / "scenarios" / mission
        for scenario in sorted(scenario_dir.rglob("*.yaml")) if scenario_dir.is_dir() else []:
            rel = scenario.relative_to(scenario_dir).with_suffix(".json")
            target = out / "simulate" / mission / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            _cli(
                source,
                ["simulate", str(plan), "--events", str(scenario), "-o", str(target)],
                codes,
                f"simulate/{mission}/{rel}",
            )
        if mission == FLY_MISSION:
            target = out / "fly" / f"{mission}.json"
            target.parent.mkdir(parents=True, exist_ok=True)
            _cli(
                source,
                ["fly", str(plan), "--vehicle", "crazyflie", "-o", str(target)],
                codes,
                f"fly/{mission}",
            )
        if mission in EXPORT_MISSIONS:
            _cli(
                source,
                ["export", str(plan), "-f", "csv", "-o", str(out / "export" / mission / "csv")],
                codes,
                f"export/{mission}/csv",
            )
            _cli(
                source,
                [
                    "export",
                    str(plan),
                    "-f",
                    "qgc",
                    "--origin",
                    ORIGIN,
                    "-o",
                    str(out / "export" / mission / "qgc"),
                ],
                codes,
                f"export/{mission}/qgc",
            )
    codes_file = out / "exit_codes.json"
    previous = json.loads(codes_file.read_text()) if codes_file.exists() else {}
    codes_file.write_text(json.dumps({**previous, **codes}, indent=1, sort_keys=True) + "\n")


def _strip(value: object, key: str = "") -> object:
    if isinstance(value, dict):
        drop = VOLATILE_KEYS | (VOLATILE_PROVENANCE_KEYS if key == "provenance" else frozenset())
        return {k: _strip(v, k) for k, v in value.items() if k not in drop}
    if isinstance(value, list):
        return [_strip(v) for v in value]
    return value


def _canonical(path: Path) -> bytes:
    data = path.read_bytes()
    if path.suffix != ".json":
        return data
    return json.dumps(_strip(json.loads(data)), sort_keys=True).encode()


def compare(a: Path, b: Path) -> list[str]:
    """Differences between two recordings: missing files and files whose content differs."""
    files_a = {
        p.relative_to(a) for p in a.rglob("*") if p.is_file() and p.name not in IGNORED_FILES
    }
    files_b = {
        p.relative_to(b) for p in b.rglob("*") if p.is_file() and p.name not in IGNORED_FILES
    }
    problems = [f"only in {a}: {p}" for p in sorted(files_a - files_b)]
    problems += [f"only in {b}: {p}" for p in sorted(files_b - files_a)]
    problems += [
        f"differs: {p}" for p in sorted(files_a & files_b) if _canonical(a / p) != _canonical(b / p)
    ]
    return problems


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("record", help="run every shipped mission/scenario into a folder")
    rec.add_argument("out", type=Path)
    rec.add_argument(
        "--source", type=Path, default=REPO, help="checkout whose code and inputs are run"
    )
    rec.add_argument(
        "--skip", action="append", default=[], help="mission to leave out (repeatable)"
    )
    rec.add_argument(
        "--only", action="append", default=[], help="run only this mission (repeatable)"
    )
    cmp = sub.add_parser("compare", help="compare two recordings")
    cmp.add_argument("a", type=Path)
    cmp.add_argument("b", type=Path)
    args = parser.parse_args()
    if args.command == "record":
        record(args.out.resolve(), args.source.resolve(), set(args.skip), set(args.only))
        return 0
    problems = compare(args.a, args.b)
    for line in problems:
        print(line)
    count = sum(1 for p in args.a.rglob("*") if p.is_file() and p.name not in IGNORED_FILES)
    print(
        f"{count} files in {args.a}: "
        + (
            "byte-identical (timings and versions aside)"
            if not problems
            else f"{len(problems)} differences"
        )
    )
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main())
