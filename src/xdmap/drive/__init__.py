"""The raw-drive contract (architecture section 3): format, writer, reader and validator.

The names below load their module when first used, so that a light submodule (the contract's
``format``, the KITTI-360 ``layout`` the DAG reads) does not load the reader, the validator and
the writer with it."""

from importlib import import_module

_HOMES = {"DriveError": "format", "DriveMeta": "format", "Scan": "format", "RawDrive": "reader",
          "validate_drive": "validate", "DriveWriter": "writer"}

__all__ = ["DriveError", "DriveMeta", "DriveWriter", "RawDrive", "Scan", "validate_drive"]


def __getattr__(name: str):
    if name in _HOMES:
        value = getattr(import_module(f"xdmap.drive.{_HOMES[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'xdmap.drive' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_HOMES])
