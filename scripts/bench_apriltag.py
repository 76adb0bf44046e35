"""Accuracy of the AprilTag corners found in rendered images, against their analytic projection:
random views of a tag (:mod:`vsplan_sim.tag_study`), the error of every corner [px], and how it depends
on the tag's size in the image.

    python scripts/bench_apriltag.py [--views 100] [--seed 0] [--family 36h11] [--size 0.16]
                                     [--distance 0.35 2.5] [--tilt 60]

The camera is 512 x 512 px with fx = fy = 800 px; the distance range decides the tag's size in
pixels (0.16 m from 0.35 to 2.5 m: about 40 to 350 px wide).
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

from vsplan.camera import Camera
from vsplan.machine import describe_machine
from vsplan.target import AprilTag
from vsplan_cli.script import positive_int, run_script
from vsplan_sim.tag_study import corner_errors, random_views, tag_scenario

#: Bins of the tag's size in the image [px] (the square root of its area).
SIZE_BINS = (0, 20, 30, 45, 60, 100, 150, 250, 10_000)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--views", type=positive_int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--family", default="36h11")
    parser.add_argument("--id", type=int, default=7)
    parser.add_argument("--size", type=float, default=0.16, help="edge of the black square [m]")
    parser.add_argument("--distance", type=float, nargs=2, default=(0.35, 2.5), metavar=("MIN", "MAX"))
    parser.add_argument("--tilt", type=float, default=60.0, help="largest angle from the tag's normal [deg]")
    args = parser.parse_args()
    tag = AprilTag(args.family, args.id, args.size)
    scenario = tag_scenario(Camera(512, 512, 800.0, 800.0, 256.0, 256.0), tag)
    rng = np.random.default_rng(args.seed)
    views = random_views(scenario, args.views, rng, tuple(args.distance), args.tilt)
    start = time.perf_counter()
    result = corner_errors(scenario, views)
    elapsed = time.perf_counter() - start
    print(f"machine: {describe_machine()}")
    print(
        f"tag {tag.family} id {tag.id}, {tag.size_m} m; {len(views)} views at {args.distance[0]}-"
        f"{args.distance[1]} m, up to {args.tilt:g} deg off the normal; "
        f"{elapsed / len(views) * 1e3:.1f} ms per view"
    )
    found = result.found
    print(f"found in {found.sum()} of {len(views)} views")
    for view in np.flatnonzero(~found):
        print(f"  view {view}: {result.missing[view]}")
    e = result.error_px[found]
    if len(e):
        print(
            f"corner error [px]: mean {e.mean():.3f}, median {np.median(e):.3f}, "
            f"p95 {np.percentile(e, 95):.3f}, max {e.max():.3f}"
        )
    print(f"{'tag size [px]':>14} {'views':>6} {'mean':>7} {'max':>7}")
    side = result.side_px[found]
    for lo, hi in itertools.pairwise(SIZE_BINS):
        k = (side >= lo) & (side < hi)
        if k.any():
            label = f"{lo}-{hi}" if hi < SIZE_BINS[-1] else f">= {lo}"
            print(f"{label:>14} {int(k.sum()):>6} {e[k].mean():>7.3f} {e[k].max():>7.3f}")


if __name__ == "__main__":
    run_script(main)
