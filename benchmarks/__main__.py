"""Run every benchmark and print its figures: python -m benchmarks [name ...]."""

import sys

from benchmarks import bench_labels, bench_mapping, bench_poses, bench_simulate

BENCHMARKS = {"simulate": bench_simulate.main, "poses": bench_poses.main, "mapping": bench_mapping.main, "labels": bench_labels.main}

if __name__ == "__main__":
    names = sys.argv[1:] or list(BENCHMARKS)
    for name in names:
        BENCHMARKS[name]()
