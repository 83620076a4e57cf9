"""Cylinder3D speed on one core: train iterations/s (forward, Cylinder3D loss, backward, AdamW step)
and inference frames/s (point features, partition and forward) of the default-sized network on a
simulated scan of the default city's seq1 at the default (32 x 1024) and the paper's (128 x 1812)
LiDAR resolution; and the forward time of one 3x3x3 SubMConv3d of the plain-torch sparse backend on
that scan's voxel grid (with and without building its rulebook), beside spconv's where it imports."""

from __future__ import annotations

import numpy as np
import torch

from benchmarks.common import best_of, seq1_scene
from xdmap import seeding
from xdmap.learn import sparse
from xdmap.learn.cylinder3d import Cylinder3D, Cylinder3DParams, loss, param_count, voxel_sites
from xdmap.sim import sensors
from xdmap.sim.drive import Rig

CHANNELS = 32  # width of the timed SubMConv3d layer (Cylinder3D's level-0 decoder at init_size 16)


def _scan(scene, trajectory, cfg: dict):
    rig = Rig.from_config(cfg["sensors"])
    scan, truth = sensors.lidar_scan(scene, rig.lidar, rig.T_vehicle_lidar, trajectory, 20.0, rig.lidar_noise,
                                     seeding.rng(0, "bench-cylinder3d"), 1)
    return rig, scan.xyz, scan.intensity, truth.semantic.astype(np.int64)


def _network(params: Cylinder3DParams, xyz, intensity, semantic) -> str:
    torch.manual_seed(0)
    model = Cylinder3D(params)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3, weight_decay=0.01)
    f = torch.from_numpy(params.grid.features(xyz, intensity))
    v = torch.from_numpy(params.grid.voxelize(xyz))
    b = torch.zeros(len(f), dtype=torch.int64)
    y = torch.from_numpy(semantic)

    def train_step():
        model.train()
        opt.zero_grad()
        loss(model(f, v, b, 1), y).backward()
        opt.step()

    def infer():
        model.eval()
        with torch.no_grad():
            feats = torch.from_numpy(params.grid.features(xyz, intensity))
            vox = torch.from_numpy(params.grid.voxelize(xyz))
            return model(feats, vox, b, 1).argmax(1)

    repeats = 2 if len(f) < 100_000 else 1
    t_train, _ = best_of(train_step, repeats)
    t_infer, _ = best_of(infer, repeats)
    n_vox = voxel_sites(v, b, params.grid.shape)[0].shape[0]
    return (f"{len(f) / 1e3:.0f}k points in {n_vox / 1e3:.1f}k voxels: train {1 / t_train:.2f} it/s "
            f"({1e3 * t_train:.0f} ms), inference {1 / t_infer:.2f} frames/s ({1e3 * t_infer:.0f} ms)")


def _subm_layer(params: Cylinder3DParams, xyz) -> str:
    v = torch.from_numpy(params.grid.voxelize(xyz))
    indices, _ = voxel_sites(v, torch.zeros(len(v), dtype=torch.int64), params.grid.shape)
    torch.manual_seed(0)
    feats = torch.randn(len(indices), CHANNELS)
    conv = sparse.SubMConv3d(CHANNELS, CHANNELS, 3, indice_key="bench")
    with torch.no_grad():
        t_fresh, _ = best_of(lambda: conv(sparse.SparseTensor(feats, indices, params.grid.shape, 1)), 3)
        x = sparse.SparseTensor(feats, indices, params.grid.shape, 1)
        conv(x)
        t_cached, _ = best_of(lambda: conv(x), 3)
    line = (f"SubMConv3d 3x3x3 {CHANNELS}->{CHANNELS} on {len(indices) / 1e3:.1f}k voxels of "
            f"{'x'.join(map(str, params.grid.shape))}: torch {1e3 * t_fresh:.1f} ms with its rulebook, "
            f"{1e3 * t_cached:.1f} ms reusing it")
    return line + "; " + _spconv_layer(params, indices, feats)


def _spconv_layer(params: Cylinder3DParams, indices, feats) -> str:
    try:
        import spconv.pytorch as spconv
    except ImportError:
        return "spconv is not installed"
    device = "cuda" if torch.cuda.is_available() else "cpu"
    conv = spconv.SubMConv3d(CHANNELS, CHANNELS, 3, padding=1, bias=False, indice_key="bench").to(device)
    f, idx = feats.to(device), indices.int().to(device)

    def run():
        out = conv(spconv.SparseConvTensor(f, idx, list(params.grid.shape), 1))
        if device == "cuda":
            torch.cuda.synchronize()
        return out

    with torch.no_grad():
        t, _ = best_of(run, 3)
    return f"spconv ({device}) {1e3 * t:.1f} ms with its rulebook"


def main() -> None:
    torch.set_num_threads(1)
    s1 = seq1_scene()
    params = Cylinder3DParams()
    print(f"cylinder3d default params: init_size {params.init_size}, grid {params.grid.shape}, levels {params.levels}, "
          f"{param_count(Cylinder3D(params)) / 1e6:.2f} M parameters; one core")
    for name, cfg in (("default", s1.default), ("paper", s1.paper)):
        rig, xyz, intensity, semantic = _scan(s1.scene, s1.trajectory, cfg)
        print(f"cylinder3d {name} {rig.lidar.rows}x{rig.lidar.columns}, "
              f"{_network(params, xyz, intensity, semantic)}")
        if name == "default":
            lite = Cylinder3DParams(init_size=8)
            print(f"cylinder3d {name} at init_size 8 ({param_count(Cylinder3D(lite)) / 1e6:.2f} M parameters), "
                  f"{_network(lite, xyz, intensity, semantic)}")
            print(f"cylinder3d {_subm_layer(params, xyz)}")


if __name__ == "__main__":
    main()
