"""Benchmark exact STL robustness (stlmission.maths.stl) against rtamt on a mission-like formula.

The formula, for 3 drones over T seconds: always stay in the workspace, out of 20
obstacle boxes, under the speed limit and apart from every other drone; 15 inspection
tasks each eventually held for 5 s by some drone; every drone eventually home for 10 s.
rtamt gets the same formula in its own syntax (boxes as conjunctions of comparisons,
distances and speeds with rtamt's ``sqrt``), over the same raw signals: no quantity is
precomputed for either side. Both values are checked to agree to 1e-9.

Usage: ``python -m benchmarks.bench_stl [--samples N] [--repeats R] [--rtamt-repeats R]``
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from benchmarks.harness import ratio, timed
from stlmission.maths.stl import Environment, Trace, parse, robustness

DRONES = ("d1", "d2", "d3")
DT = 0.1  # s; rtamt gets bounds in integer milliseconds so they are exact multiples


def _floats(values: np.ndarray) -> tuple[float, ...]:
    return tuple(float(v) for v in values)


def build_problem(
    n: int, seed: int = 0
) -> tuple[str, str, Environment, Trace, dict[str, list[float]]]:
    """Return (our text, rtamt text, environment, trace, rtamt dataset)."""
    rng = np.random.default_rng(seed)
    ws = ((-100.0, -100.0, 0.0), (100.0, 100.0, 60.0))
    obstacles = {}
    for j in range(20):
        centre = rng.uniform((-80, -80, 5), (80, 80, 50))
        half = rng.uniform(1, 5, 3)
        obstacles[f"obs_{j}"] = (_floats(centre - half), _floats(centre + half))
    tasks = {}
    for j in range(15):
        centre = rng.uniform((-60, -60, 10), (60, 60, 50))
        tasks[f"task_{j}"] = (_floats(centre - 15), _floats(centre + 15))
    homes = {
        f"home_{d}": ((-20.0 + 10 * i, -5.0, 0.0), (-10.0 + 10 * i, 5.0, 20.0))
        for i, d in enumerate(DRONES)
    }
    env = Environment(boxes={"workspace": ws, **obstacles, **tasks, **homes})

    positions, velocities = {}, {}
    for i, d in enumerate(DRONES):
        steps = rng.normal(0, 0.3, size=(n, 3))
        walk = np.cumsum(steps, axis=0) + np.array([-15.0 + 10 * i, 0.0, 15.0])
        positions[d] = walk
        velocities[d] = np.vstack([np.diff(walk, axis=0) / DT, np.zeros((1, 3))])
    trace = Trace(DT, positions, velocities)

    t_ms = round((n - 1) * DT * 1000)  # horizon T in ms
    t_s = t_ms / 1000

    # -- our text
    clauses = []
    for d in DRONES:
        safety = [f"in_box({d}, workspace)", f"speed({d}) <= 8"]
        safety += [f"out_box({d}, {name})" for name in obstacles]
        clauses.append(f"G[0, {t_s}] ({' & '.join(safety)})")
    pairs = [(a, b) for i, a in enumerate(DRONES) for b in DRONES[i + 1 :]]
    clauses.append(f"G[0, {t_s}] ({' & '.join(f'dist({a}, {b}) >= 2' for a, b in pairs)})")
    for name in tasks:
        some = " | ".join(f"in_box({d}, {name})" for d in DRONES)
        clauses.append(f"F[0, {t_s - 5}] G[0, 5] ({some})")
    for d in DRONES:
        clauses.append(f"F[0, {t_s - 10}] G[0, 10] in_box({d}, home_{d})")
    ours = " & ".join(f"({c})" for c in clauses)

    # -- rtamt text over variables x_d1, y_d1, z_d1, vx_d1, ...
    def rt_all(items: list[str], word: str) -> str:
        # A flat chain: rtamt's ANTLR parser slows down dramatically on deep nesting.
        return "(" + f" {word} ".join(items) + ")"

    def rt_box(d: str, box: tuple[tuple[float, ...], tuple[float, ...]]) -> str:
        lo, hi = box
        parts = []
        for axis, a, b in zip("xyz", lo, hi, strict=True):
            parts.append(f"({axis}_{d} >= {a!r})")
            parts.append(f"({axis}_{d} <= {b!r})")
        return rt_all(parts, "and")

    def rt_norm(terms: list[str]) -> str:
        return "sqrt(" + " + ".join(f"({t})*({t})" for t in terms) + ")"

    rt = []
    for d in DRONES:
        safety = [rt_box(d, ws), f"({rt_norm([f'v{a}_{d}' for a in 'xyz'])} <= 8.0)"]
        safety += [f"(not {rt_box(d, box)})" for box in obstacles.values()]
        rt.append(f"(always[0ms:{t_ms}ms] {rt_all(safety, 'and')})")
    dists = [f"({rt_norm([f'{a}_{p} - {a}_{q}' for a in 'xyz'])} >= 2.0)" for p, q in pairs]
    rt.append(f"(always[0ms:{t_ms}ms] {rt_all(dists, 'and')})")
    for box in tasks.values():
        some = rt_all([rt_box(d, box) for d in DRONES], "or")
        rt.append(f"(eventually[0ms:{t_ms - 5000}ms] (always[0ms:5000ms] {some}))")
    for d in DRONES:
        home = rt_box(d, homes[f"home_{d}"])
        rt.append(f"(eventually[0ms:{t_ms - 10000}ms] (always[0ms:10000ms] {home}))")
    theirs = rt_all(rt, "and")

    data: dict[str, list[float]] = {"time": [i * DT for i in range(n)]}
    for d in DRONES:
        for j, axis in enumerate("xyz"):
            data[f"{axis}_{d}"] = positions[d][:, j].tolist()
            data[f"v{axis}_{d}"] = velocities[d][:, j].tolist()
    return ours, theirs, env, trace, data


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=10_000, help="trace length (default 10000)")
    parser.add_argument("--repeats", type=int, default=5, help="runs of ours (median)")
    parser.add_argument("--rtamt-repeats", type=int, default=1, help="runs of rtamt (median)")
    args = parser.parse_args(argv)
    if args.samples < 200:
        parser.error("--samples must be >= 200 (the formula holds 10 s windows at dt = 0.1 s)")

    import rtamt

    ours_text, rt_text, env, trace, data = build_problem(args.samples)
    formula = parse(ours_text)
    n_nodes = sum(1 for _ in formula.subformulas())

    ours_value, ours_time = timed(lambda: robustness(formula, trace, env), args.repeats)

    spec = rtamt.StlDiscreteTimeSpecification()
    for key in data:
        if key != "time":
            spec.declare_var(key, "float")
    # rtamt ignores ``spec.unit``: the bounds carry an explicit "ms" suffix instead.
    spec.set_sampling_period(round(DT * 1000), "ms", 0.1)
    spec.spec = rt_text
    spec.parse()

    def run_rtamt() -> float:
        return float(spec.evaluate(data)[0][1])

    rt_value, rt_time = timed(run_rtamt, args.rtamt_repeats)
    if abs(ours_value - rt_value) > 1e-9:
        print(f"MISMATCH: ours {ours_value!r} rtamt {rt_value!r}", file=sys.stderr)
        return 1

    print(f"mission formula: 3 drones, {n_nodes} nodes, {args.samples} samples at dt = {DT} s")
    print("both evaluate the same raw signals (rtamt computes distances and speeds with")
    print("its sqrt; nothing is precomputed). Times exclude parsing for both.")
    print(f"robustness: ours {ours_value:.12g}  rtamt {rt_value:.12g}  (agree to 1e-9)")
    print()
    print(f"{'evaluator':<24}{'time [s]':>12}{'runs':>6}")
    print(f"{'stlmission.maths.stl (exact)':<24}{ours_time:>12.4f}{args.repeats:>6}")
    print(f"{'rtamt (discrete, offline)':<24}{rt_time:>12.4f}{args.rtamt_repeats:>6}")
    print(f"{'ratio rtamt / ours':<24}{ratio(rt_time, ours_time):>12.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
