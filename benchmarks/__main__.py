"""Run every benchmark and print its figures: python -m benchmarks [name ...]."""

import sys

from benchmarks import (bench_browser, bench_ceiling, bench_cylinder3d, bench_labels, bench_mapping,
                        bench_mask2former, bench_odometry, bench_poses, bench_simulate)

BENCHMARKS = {"simulate": bench_simulate.main, "poses": bench_poses.main, "odometry": bench_odometry.main,
              "mapping": bench_mapping.main, "labels": bench_labels.main,
              "mask2former": bench_mask2former.main, "cylinder3d": bench_cylinder3d.main, "browser": bench_browser.main,
              "ceiling": bench_ceiling.main}

if __name__ == "__main__":
    names = sys.argv[1:] or list(BENCHMARKS)
    if names[0] == "browser" and len(names) > 1:  # python -m benchmarks browser PAGE_FOLDER ...
        bench_browser.main(names[1:])
    else:
        for name in names:
            BENCHMARKS[name]()
