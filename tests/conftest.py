"""Shared fixtures: small hand-made scenes with known answers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from xdmap import labels
from xdmap.config import load_config
from xdmap.sim.city import OBJECT_COLUMNS, City, CityParams
from xdmap.sim.trajectory import Trajectory

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def ci_config() -> dict:
    return load_config(REPO / "config" / "ci.yaml")


def straight_city(objects: list[dict], params: CityParams) -> City:
    """One straight road along +x from (-200, 0) to (400, 0) with the given objects and no moving cars."""
    nodes = pd.DataFrame({"node": [0, 1], "i": [0, 1], "j": [0, 0], "x": [-200.0, 400.0], "y": [0.0, 0.0]})
    edges = pd.DataFrame({"edge": [0], "a": [0], "b": [1], "length": [600.0]})
    polylines = {0: np.stack([np.linspace(-200.0, 400.0, 301), np.zeros(301)], axis=1)}
    rows = []
    for k, o in enumerate(objects):
        row = {c: np.nan for c in OBJECT_COLUMNS}
        row.update({"id": 3 + k, "instance": 3 + k, "label": labels.KINDS[o["kind"]][0]})
        row.update(o)
        rows.append(row)
    table = pd.DataFrame(rows, columns=OBJECT_COLUMNS).astype({"id": "int64", "label": "uint8", "instance": "int64"})
    moving = pd.DataFrame({c: pd.Series(dtype="float64") for c in
                           ["id", "edge", "s0", "speed", "direction", "length", "width", "height"]})
    return City("straight", params, nodes, edges, polylines, table, moving)


def straight_trajectory(speed: float, duration: float, x0: float = 0.0) -> Trajectory:
    """Constant speed along +x on y = 0."""
    t = np.linspace(0.0, duration, 2001)
    s = speed * t
    return Trajectory(s=s, x=x0 + s, y=np.zeros_like(s), yaw=np.zeros_like(s), t=t, edges=((0, 1),))


@pytest.fixture(scope="session")
def city_params(ci_config) -> CityParams:
    return CityParams.from_config(ci_config["cities"]["tiny"])


@pytest.fixture(scope="session")
def ci_drive(ci_config, tmp_path_factory) -> Path:
    """The ci_a synthetic drive of config/ci.yaml (16x256 LiDAR, 192x72 camera, ~56 frames)."""
    from xdmap.sim.drive import Rig, city_from_config, simulate_sequence

    spec = ci_config["sequences"]["ci_a"]
    return simulate_sequence("ci_a", city_from_config("tiny", ci_config), [tuple(r) for r in spec["route"]],
                             spec["speed_mps"], Rig.from_config(ci_config["sensors"]), ci_config["seed"],
                             tmp_path_factory.mktemp("drives") / "ci_a")
