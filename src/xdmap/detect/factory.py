"""The detectors by name (config ``detector.kind``): an explicit table, no self-registration."""

from __future__ import annotations

from collections.abc import Callable

from xdmap.detect import imported, mask2former, simulated
from xdmap.detect.base import Detector
from xdmap.drive import RawDrive


def _simulated(section: dict, drive: RawDrive, seed: int) -> Detector:
    return simulated.from_config(section, drive, seed)


def _mask2former(section: dict, drive: RawDrive, seed: int) -> Detector:
    return mask2former.from_config(section)


def _imported(section: dict, drive: RawDrive, seed: int) -> Detector:
    return imported.from_config(section, drive.meta.sequence, (drive.meta.camera.height, drive.meta.camera.width))


DETECTORS: dict[str, Callable[[dict, RawDrive, int], Detector]] = {
    "simulated": _simulated,
    "mask2former": _mask2former,
    "imported": _imported,
}
"""kind -> factory(validated ``detector`` section, drive, master seed); the schema's enum lists the same kinds."""


def make_detector(section: dict, drive: RawDrive, seed: int) -> Detector:
    """The detector named by the validated ``detector`` config section, for one drive."""
    kind = section["kind"]
    if kind not in DETECTORS:
        raise ValueError(f"config: detector.kind: unknown detector '{kind}' (expected one of: {', '.join(DETECTORS)})")
    return DETECTORS[kind](section, drive, seed)
