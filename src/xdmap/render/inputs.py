"""A LiDAR network's range-image inputs of one sequence in memory and on disk (inputs.npz),
written a frame at a time by xdmap.render.range_image and read a frame at a time by the trainers."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from xdmap.artifacts import ArtifactError
from xdmap.artifacts.frames import FrameStack, frame_array, open_frames, write_frames


@dataclass(frozen=True, eq=False)
class NetworkInputs:
    """Range-image inputs of a LiDAR network for F frames of one sequence (inputs.npz):

    frames    [F] int64
    channels  [F][C,H,W] float16  range, x, y, z (m, LiDAR frame), intensity; 0 where no return
    valid     [F][H,W] bool       pixels that hold a return
    Deskewed to the trigger pose (motion_compensation) or as measured. Indexed by frame
    position: stacked arrays in memory, :class:`FrameStack` when loaded.
    """

    sequence: str
    motion_compensation: bool
    frames: np.ndarray
    channels: Any
    valid: Any

    def __post_init__(self):
        F = len(self.frames)
        if self.channels.shape[0] != F or tuple(self.valid.shape) != (F, *self.channels.shape[2:]):
            raise ValueError(f"inputs {self.sequence}: {F} frames, channels {self.channels.shape}, valid "
                             f"{self.valid.shape} (expected [F,C,H,W] and [F,H,W])")

    @staticmethod
    def from_frames(sequence: str, motion_compensation: bool, channel_shape: tuple[int, int, int],
                    frames: Iterable[tuple[int, np.ndarray, np.ndarray]]) -> "NetworkInputs":
        """In memory, from (frame, channels [C,H,W] float16, valid [H,W] bool) in order."""
        numbers, chans, valid = [], [], []
        for frame, c, v in frames:
            numbers.append(int(frame))
            chans.append(frame_array(f"inputs {sequence} frame {frame}", "channels", c, "float16", channel_shape))
            valid.append(frame_array(f"inputs {sequence} frame {frame}", "valid", v, "bool", channel_shape[1:]))
        return NetworkInputs(sequence, motion_compensation, np.array(numbers, np.int64),
                             np.array(chans, np.float16).reshape(len(chans), *channel_shape),
                             np.array(valid, bool).reshape(len(valid), *channel_shape[1:]))


def write_inputs(path: str | Path, sequence: str, motion_compensation: bool, channel_shape: tuple[int, int, int],
                 frames: Iterable[tuple[int, np.ndarray, np.ndarray]]) -> int:
    """inputs.npz from (frame, channels [C,H,W] float16, valid [H,W] bool), streamed one frame at
    a time (ValueError naming a wrong array, and no file left). Returns the frame count."""
    C, H, W = (int(v) for v in channel_shape)
    identity = {"artifact": "inputs", "sequence": sequence, "mc": "mc" if motion_compensation else "nomc",
                "image_shape": [H, W], "channels": C}
    spec = {"channels": ("float16", (C, H, W)), "valid": ("bool", (H, W))}
    return write_frames(path, identity, ((f, {"channels": c, "valid": v}) for f, c, v in frames), spec)


def save_inputs(path: str | Path, inputs: NetworkInputs) -> None:
    write_inputs(path, inputs.sequence, inputs.motion_compensation, inputs.channels.shape[1:],
                 ((f, inputs.channels[k], inputs.valid[k]) for k, f in enumerate(inputs.frames)))


def load_inputs(path: str | Path, **expect: str) -> NetworkInputs:
    """The inputs with their frame count checked; each frame is read when indexed."""
    keys, record, archive, small = open_frames(path, "inputs", ("sequence", "mc"), expect, {"frames": ("int64", 1)})
    C = record.get("channels")
    if not (isinstance(C, int) and C > 0):
        raise ArtifactError(path, "channels", "the number of input channels (a positive integer)", repr(C))
    F, (H, W) = len(small["frames"]), keys["image_shape"]
    try:
        return NetworkInputs(keys["sequence"], keys["mc"] == "mc", small["frames"],
                             FrameStack(archive, "channels", "float16", F, frame_shape=(C, H, W)),
                             FrameStack(archive, "valid", "bool", F, frame_shape=(H, W)))
    except ValueError as err:
        raise ArtifactError(path, "arrays", "consistent frame counts and image sizes", str(err)) from err
