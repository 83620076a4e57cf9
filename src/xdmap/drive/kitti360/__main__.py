"""``python -m xdmap.drive.kitti360 ROOT DRIVE OUT --sequence NAME [--first N --last M] [--columns W]``."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from xdmap.drive.format import DriveError
from xdmap.drive.kitti360.importer import import_kitti360
from xdmap.drive.kitti360.layout import frame_range
from xdmap.drive.kitti360.velodyne import DEFAULT_COLUMNS


def main(argv: list[str] | None = None) -> int:
    """``python -m xdmap.drive.kitti360 ROOT DRIVE OUT --sequence NAME [--first N --last M]``: exit 0
    having written the drive, 1 naming the offending file and field."""
    parser = argparse.ArgumentParser(prog="python -m xdmap.drive.kitti360",
                                     description="Import one KITTI-360 drive as an XD-MAP raw drive.")
    parser.add_argument("root", type=Path, help="the KITTI-360 folder (calibration/, data_3d_raw/, ...)")
    parser.add_argument("drive", help="e.g. 2013_05_28_drive_0000_sync")
    parser.add_argument("out", type=Path, help="the drive folder to write")
    parser.add_argument("--sequence", required=True, help="the sequence name the config gives this drive")
    parser.add_argument("--first", type=int, default=None, help="first KITTI-360 frame index (inclusive)")
    parser.add_argument("--last", type=int, default=None, help="last KITTI-360 frame index (inclusive)")
    parser.add_argument("--columns", type=int, default=DEFAULT_COLUMNS, help="firing columns per turn")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    frames = frame_range(args.first, args.last)
    try:
        report = import_kitti360(args.root, args.drive, args.out, args.sequence, frames, args.columns)
    except DriveError as err:
        print(f"import failed: {err}", file=sys.stderr)
        return 1
    print(f"wrote {len(report.frames)} frames to {report.path}; left out: "
          f"{ {k: len(v) for k, v in report.left_out.items() if v} }")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
