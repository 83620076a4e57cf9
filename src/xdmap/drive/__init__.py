"""The raw-drive contract (architecture section 3): format, writer, reader and validator."""

from xdmap.drive.format import DriveError, DriveMeta, Scan
from xdmap.drive.reader import RawDrive
from xdmap.drive.validate import validate_drive
from xdmap.drive.writer import DriveWriter

__all__ = ["DriveError", "DriveMeta", "DriveWriter", "RawDrive", "Scan", "validate_drive"]
