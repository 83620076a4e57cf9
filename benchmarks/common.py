"""What the benchmarks share: the default city's seq1 scene and a best-of-n timer."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from xdmap.config import load_config
from xdmap.sim.city import City
from xdmap.sim.drive import city_from_config
from xdmap.sim.scene import MovingCars, Scene
from xdmap.sim.trajectory import Trajectory, drive

REPO = Path(__file__).resolve().parents[1]


@dataclass(frozen=True, eq=False)
class Seq1:
    """The default and paper configs, the default city, seq1's trajectory and its ray-cast scene."""

    default: dict
    paper: dict
    city: City
    trajectory: Trajectory
    scene: Scene


def seq1_scene() -> Seq1:
    default = load_config(REPO / "config" / "config.yaml")
    city = city_from_config("town", default)
    spec = default["sequences"]["seq1"]
    trajectory = drive(city, [tuple(r) for r in spec["route"]], spec["speed_mps"])
    scene = Scene(city, MovingCars.from_city(city, set(trajectory.edges))[0])
    return Seq1(default, load_config(REPO / "config" / "paper.yaml"), city, trajectory, scene)


def best_of(fn, repeats: int) -> tuple[float, object]:
    """(fastest of ``repeats`` timed calls in s, the last result), after one warm-up call."""
    fn()
    best, out = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out
