"""Variants: points of the experiment matrix (architecture section 7), with readable names.

A name is ``{method}_r{range}_f{rate}_{mc|nomc}``: method xdmap, b1 or b2; element range tau
in m; training sampling rate in Hz (a decimal point written as p: f0p5 = 0.5 Hz); motion
compensation on or off. E.g. ``xdmap_r50_f10_mc``, ``b2_r50_f10_nomc``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

METHODS = ("xdmap", "b1", "b2")
TASKS = ("semantic2d", "panoptic2d", "semantic3d")
"""The models' tasks, the other axis of the experiment matrix: each trains on label variants."""
_NAME = re.compile(r"^(xdmap|b1|b2)_r(\d+)_f(\d+(?:p\d+)?)_(mc|nomc)$")


@dataclass(frozen=True)
class Variant:
    method: str
    range_m: int
    rate_hz: float
    motion_compensation: bool

    @property
    def name(self) -> str:
        rate = f"{self.rate_hz:g}".replace(".", "p")
        return f"{self.method}_r{self.range_m}_f{rate}_{'mc' if self.motion_compensation else 'nomc'}"

    @staticmethod
    def parse(name: str) -> "Variant":
        m = _NAME.match(name)
        if m is None:
            raise ValueError(f"variant '{name}': expected {{xdmap|b1|b2}}_r<range m>_f<rate Hz, p for the point>_"
                             f"{{mc|nomc}}, e.g. xdmap_r50_f10_mc")
        range_m, rate_hz = int(m.group(2)), float(m.group(3).replace("p", "."))
        if range_m <= 0 or rate_hz <= 0:
            raise ValueError(f"variant '{name}': range r{m.group(2)} and rate f{m.group(3)}: expected both > 0 "
                             f"(an element range in m, a training sampling rate in Hz)")
        return Variant(m.group(1), range_m, rate_hz, m.group(4) == "mc")


def paper_matrix() -> list[Variant]:
    """The paper's experiments: baselines [10 Hz, 50 m] x MC; range [xdmap, 10 Hz] x MC; rate [xdmap, 50 m, MC]."""
    out = [Variant(m, 50, 10.0, mc) for m in METHODS for mc in (False, True)]
    out += [Variant("xdmap", r, 10.0, mc) for r in (30, 70) for mc in (False, True)]
    out += [Variant("xdmap", 50, rate, True) for rate in (0.5, 2.0)]
    return out


def sampled_frames(train_frames, frame_rate_hz: float, rate_hz: float) -> list[int]:
    """Training frames kept at rate_hz from a sequence recorded at frame_rate_hz: every k-th,
    k = round(frame_rate / rate) (at least 1), counted over the sorted train frames."""
    step = max(int(round(frame_rate_hz / rate_hz)), 1)
    return sorted(int(f) for f in train_frames)[::step]
