"""Benchmark the image coverage of a plan on its structure mesh (not a test).

    nice python -m benchmarks.bench_coverage out/plan.json --runs 3

Prints, for the plan's photos on its structure (the mission's mesh file is found from
the current folder, as for ``stlmission report``):

* the whole coverage (:func:`stlmission.camera.coverage.task_coverage`): median, min and
  max wall time of ``--runs`` runs, with the number of photos and surface samples, and
  the same for the baseline of the same run: every triangle of the mesh projected into
  every photo (no k-d tree of :class:`~stlmission.camera.coverage.Occluders`, the code
  before it), with the ratio of the medians and whether both give the same best GSD on
  every sample (indexing the mesh, once per coverage, is left out of both);
* the occlusion test on the same rays against trimesh's ray casting (baseline, same
  run): the rays from the first ``--photos`` photos to the samples in their image,
  tested by :func:`~stlmission.camera.coverage.occluded_in_view` and by
  ``mesh.ray.intersects_location`` (a hit nearer than the sample occludes it); the time
  per ray of each, their ratio, and whether the two agree ray by ray.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from benchmarks.harness import ratio, repeat


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("plan")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--photos", type=int, default=20)
    parser.add_argument("--no-baseline", action="store_true")
    args = parser.parse_args()

    import stlmission
    from stlmission.camera import coverage as cov
    from stlmission.geometry.structure import scene_structure

    plan = stlmission.load_plan(args.plan)
    model = scene_structure(plan.scene)

    class Everything(cov.Occluders):
        """The baseline: every triangle is a candidate occluder of every photo."""

        def near(self, origin: np.ndarray, reach: float) -> np.ndarray:
            return np.arange(len(self.triangles))

    indexed = cov.Occluders.of(np.asarray(model.mesh.triangles))
    everything = Everything(**{f: getattr(indexed, f) for f in vars(indexed)})

    def timed(occluders: cov.Occluders) -> tuple[list[float], tuple[cov.TaskCoverage, ...]]:
        runs = repeat(lambda: cov.task_coverage(plan, model, plan.photos, occluders), args.runs)
        return [r.wall_s for r in runs], runs[-1].value

    times, result = timed(indexed)
    samples = sum(c.samples for c in result)
    print(
        f"coverage of {plan.scene.mission.name}: {len(plan.photos)} photos, {samples} "
        f"samples, {len(model.mesh.faces)} mesh triangles: median {statistics.median(times):.2f} s "
        f"(min {min(times):.2f}, max {max(times):.2f}) over {args.runs} runs"
    )
    print("  least covered:", min(result, key=lambda c: c.covered_fraction).row())
    if not args.no_baseline:
        base, reference = timed(everything)
        same = all(
            np.array_equal(a.best_gsd_mm, b.best_gsd_mm)
            for a, b in zip(result, reference, strict=True)
        )
        print(
            f"baseline (every triangle per photo): median {statistics.median(base):.2f} s "
            f"(min {min(base):.2f}, max {max(base):.2f}); x "
            f"{ratio(statistics.median(base), statistics.median(times)):.1f} faster; "
            f"same best GSD on every sample: {same}"
        )

    # The occlusion test against trimesh on the same rays.
    mesh = model.mesh
    triangles = np.asarray(mesh.triangles)
    photos = plan.photos[: args.photos]
    frames = cov.Frames.of(
        np.array([p.position_m for p in photos]),
        np.array([p.yaw_rad for p in photos]),
        np.array([p.gimbal_pitch_rad for p in photos]),
    )
    points = np.concatenate([c.surface.points for c in result])
    ours_t, theirs_t, rays, agree = 0.0, 0.0, 0, True
    for k, photo in enumerate(photos):
        camera = plan.scene.mission.camera_of(photo.drone)
        tan = camera.half_fov_tan
        r = points - frames.origin[k]
        depth = r @ frames.axis[k]
        inside = (
            (depth > 0)
            & (np.abs(r @ frames.right[k]) <= depth * tan[0])
            & (np.abs(r @ frames.up[k]) <= depth * tan[1])
        )
        targets = points[inside]
        if len(targets) == 0:
            continue
        t0 = time.perf_counter()
        ours = cov.occluded_in_view(frames, k, tan, targets, triangles)
        t1 = time.perf_counter()
        d = targets - frames.origin[k]
        reach = np.linalg.norm(d, axis=1)
        locations, index, _ = mesh.ray.intersects_location(
            np.repeat(frames.origin[k][None], len(d), axis=0),
            d / reach[:, None],
            multiple_hits=True,
        )
        theirs = np.zeros(len(d), dtype=bool)
        near = np.linalg.norm(locations - frames.origin[k], axis=1) < reach[index] * (1 - 1e-6)
        theirs[index[near]] = True
        t2 = time.perf_counter()
        ours_t, theirs_t, rays = ours_t + t1 - t0, theirs_t + t2 - t1, rays + len(d)
        agree = agree and bool(np.array_equal(ours, theirs))
    if rays:
        print(
            f"occlusion on {rays} rays of {len(photos)} photos: ours {1e6 * ours_t / rays:.1f} "
            f"us/ray, trimesh ray casting {1e6 * theirs_t / rays:.1f} us/ray (x "
            f"{theirs_t / max(ours_t, 1e-12):.1f}); same verdict on every ray: {agree}"
        )


if __name__ == "__main__":
    main()
