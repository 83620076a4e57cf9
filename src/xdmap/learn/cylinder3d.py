"""Cylinder3D (Zhu et al., CVPR 2021, "Cylindrical and Asymmetrical 3D Convolution Networks for
LiDAR Segmentation"): point-wise semantic segmentation of a LiDAR scan into background, pole,
traffic light and traffic sign.

The pipeline, one line per step (:meth:`Cylinder3D.forward`):

1. cylindrical partition: each point falls in a (ρ, φ, z) voxel, :class:`CylinderGrid`; its 9
   input features are (ρ, φ, z) minus the voxel centre, ρ, φ, z, x, y and intensity;
2. a point MLP lifts the 9 features to 256, and a scatter-max pools them per voxel, then a
   Linear + ReLU compresses the voxel features to 16;
3. the asymmetric sparse 3D U-Net: a ResContextBlock, ``levels`` ResBlocks of asymmetric residual
   convolutions (1×3×3 / 3×1×3 pairs) each ending in a strided convolution (the first two also pool
   the height: stride (2,2,2), the others (2,2,1)), as many UpBlocks (inverse convolution, skip sum,
   asymmetric convolutions), the dimension-decomposition context module (ReconBlock: 3×1×1, 1×3×1
   and 1×1×3 convolutions, each BN + sigmoid, summed, times the input), its concatenation with the
   decoder output, and a 3×3×3 convolution to voxel logits;
4. point-wise refinement (the paper's module, which the public code leaves out): each point's
   voxel feature from the last decoder level, concatenated with its own point-MLP feature, goes
   through a small MLP whose output is added to its voxel's logits, so that points sharing a voxel
   can differ.

Activations are LeakyReLU applied before BatchNorm1d in the U-Net, as in the authors' code. The
sparse convolutions come from :mod:`xdmap.learn.sparse` (plain torch, CPU) or spconv (CUDA).
Departures from the public code: bins are (max - min) / n wide (the code divides by n - 1, which
leaves the last bin outside the range), the default limits are widened for poles and signs (see
:class:`CylinderGrid`), and each kernel shape at one resolution has its own indice key (spconv 2
refuses to share a key between kernel shapes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import cast

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from xdmap import labels
from xdmap.learn.lovasz import lovasz_softmax
from xdmap.learn.sparse import SparseOps, keys_to_indices, make_backend, site_keys, sparse_ops

N_FEATURES = 9
CONFIG_PATH = "training.semantic3d.model"


# ------------------------------------------------------------------------------------ partition

@dataclass(frozen=True)
class CylinderGrid:
    """Cylindrical voxel grid in the LiDAR frame. shape: (n_rho, n_phi, n_z) bins; rho_m: (min, max)
    horizontal range in m; z_m: (min, max) height in m; φ always covers [-π, π) rad. Bins are
    uniform, (max - min) / n wide. The defaults widen SemanticKITTI's (50 m, z in [-4, 2] m, which
    cuts off signs and lights): the LiDAR sits ~1.9 m above the ground and poles reach 9 m."""

    shape: tuple[int, int, int] = (240, 180, 16)
    rho_m: tuple[float, float] = (0.0, 72.0)
    z_m: tuple[float, float] = (-4.0, 10.0)

    def __post_init__(self):
        if len(self.shape) != 3 or any(not isinstance(n, (int, np.integer)) or n < 1 for n in self.shape):
            raise ValueError(f"{CONFIG_PATH}.grid: expected 3 positive ints (n_rho, n_phi, n_z), found {self.shape}")
        if not (0.0 <= self.rho_m[0] < self.rho_m[1]):
            raise ValueError(f"{CONFIG_PATH}.rho_m: expected 0 <= min < max (m), found {self.rho_m}")
        if not (self.z_m[0] < self.z_m[1]):
            raise ValueError(f"{CONFIG_PATH}.z_m: expected min < max (m), found {self.z_m}")
        object.__setattr__(self, "shape", tuple(int(n) for n in self.shape))
        object.__setattr__(self, "rho_m", tuple(float(v) for v in self.rho_m))
        object.__setattr__(self, "z_m", tuple(float(v) for v in self.z_m))

    @property
    def lower(self) -> tuple[float, float, float]:
        """(ρ min m, φ min rad, z min m)."""
        return self.rho_m[0], -math.pi, self.z_m[0]

    @property
    def interval(self) -> tuple[float, float, float]:
        """Bin size (ρ m, φ rad, z m)."""
        upper = (self.rho_m[1], math.pi, self.z_m[1])
        return cast(tuple[float, float, float], tuple((u - lo) / n for u, lo, n in zip(upper, self.lower, self.shape)))

    def polar(self, xyz) -> tuple:
        """(ρ [N] m, φ [N] rad in [-π, π], z [N] m), float64, of points xyz [N,3] (m, LiDAR frame;
        numpy or torch, and the outputs are of the same kind)."""
        p, back = _as_torch(xyz)
        p = p.to(torch.float64)
        return tuple(back(v) for v in _polar(p))

    def voxelize(self, xyz):
        """[N,3] int64 voxel indices (i_ρ, i_φ, i_z) of points xyz [N,3] (m). Points outside the limits
        are clipped into the boundary voxels; φ = π falls in the last φ bin with the points just below
        it, φ = -π in bin 0 (the seam between bins n_phi - 1 and 0 lies at φ = ±π)."""
        p, back = _as_torch(xyz)
        return back(self._voxelize(torch.stack(_polar(p.to(torch.float64)), 1)))

    def features(self, xyz, intensity):
        """[N,9] float32 Cylinder3D point features (Δρ, Δφ, Δz, ρ, φ, z, x, y, intensity) of points xyz
        [N,3] (m) with intensity [N] (any unit): Δ = the point's (ρ m, φ rad, z m) minus its voxel's
        centre, unclipped (a clipped point lies outside its voxel and says so)."""
        p, back = _as_torch(xyz)
        p = p.to(torch.float64)
        inten, _ = _as_torch(intensity)
        pol = torch.stack(_polar(p), 1)
        vox = self._voxelize(pol)
        lower = torch.tensor(self.lower, dtype=torch.float64, device=p.device)
        centre = lower + (vox.to(torch.float64) + 0.5) * torch.tensor(self.interval, dtype=torch.float64,
                                                                        device=p.device)
        out = torch.cat([pol - centre, pol, p[:, :2], inten.to(p.device, torch.float64).reshape(-1, 1)], 1)
        return back(out.to(torch.float32))

    def _voxelize(self, pol: torch.Tensor) -> torch.Tensor:
        lower = torch.tensor(self.lower, dtype=torch.float64, device=pol.device)
        interval = torch.tensor(self.interval, dtype=torch.float64, device=pol.device)
        top = torch.tensor(self.shape, device=pol.device) - 1
        idx = torch.floor((pol - lower) / interval).to(torch.int64)
        return torch.minimum(idx.clamp_min(0), top)


def _polar(p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    return torch.hypot(p[:, 0], p[:, 1]), torch.atan2(p[:, 1], p[:, 0]), p[:, 2]


def _as_torch(a):
    """(torch tensor of a, function that turns a result back into a's kind: numpy in, numpy out)."""
    if isinstance(a, torch.Tensor):
        return a, lambda t: t
    return torch.from_numpy(np.ascontiguousarray(a)), lambda t: t.cpu().numpy()


# ------------------------------------------------------------------------------------ parameters

@dataclass(frozen=True)
class Cylinder3DParams:
    """Every size of the network. grid: the cylindrical partition; init_size: channels of the first
    U-Net level (Cylinder3D: 32; this lite default 16); level d has init_size * 2**d; point_mlp: widths of
    the point MLP (Cylinder3D: 64, 128, 256, 256; BN + ReLU after all but the last); compress: voxel
    feature width entering the U-Net (Cylinder3D: 16); levels: down/up blocks (Cylinder3D: 4);
    height_pool_levels: how many of the first down blocks also halve z (Cylinder3D: 2); head_hidden:
    hidden width of the point-wise refinement MLP; n_classes: output classes."""

    grid: CylinderGrid = field(default_factory=CylinderGrid)
    init_size: int = 4
    point_mlp: tuple[int, ...] = (32, 64, 128)
    compress: int = 16
    levels: int = 4
    height_pool_levels: int = 2
    head_hidden: int = 64
    n_classes: int = 1 + len(labels.OBJECT_CLASSES)  # background, pole, traffic light, traffic sign

    def __post_init__(self):
        object.__setattr__(self, "point_mlp", tuple(self.point_mlp))
        for name in ("init_size", "compress", "levels", "head_hidden", "n_classes"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"{CONFIG_PATH}.{name}: expected a positive int, found {v!r}")
        if not self.point_mlp or any(not isinstance(w, int) or w < 1 for w in self.point_mlp):
            raise ValueError(f"{CONFIG_PATH}.point_mlp: expected a non-empty list of positive ints, found "
                             f"{list(self.point_mlp)}")
        if not (0 <= self.height_pool_levels <= self.levels):
            raise ValueError(f"{CONFIG_PATH}.height_pool_levels: expected an int in [0, levels={self.levels}], "
                             f"found {self.height_pool_levels!r}")

    @staticmethod
    def from_config(section: dict) -> "Cylinder3DParams":
        """From plain keys: grid [3 ints], rho_m [min, max], z_m [min, max], init_size, point_mlp [ints],
        compress, levels, height_pool_levels, head_hidden, n_classes; each optional. ``sparse_backend``
        is allowed and left to :func:`model_from_config`. An unknown key raises ValueError naming it."""
        grid_keys = {"grid": "shape", "rho_m": "rho_m", "z_m": "z_m"}
        own = set(Cylinder3DParams.__dataclass_fields__) - {"grid"}
        unknown = sorted(set(section) - own - set(grid_keys) - {"sparse_backend"})
        if unknown:
            raise ValueError(f"{CONFIG_PATH}: unknown key(s) {unknown} (expected some of "
                             f"{sorted(own | set(grid_keys))})")
        for k in set(section) & {"grid", "rho_m", "z_m", "point_mlp"}:
            if not isinstance(section[k], (list, tuple)):
                raise ValueError(f"{CONFIG_PATH}.{k}: expected a list, found {section[k]!r}")
        for k in set(section) & {"rho_m", "z_m"}:
            if len(section[k]) != 2 or not all(isinstance(v, (int, float)) for v in section[k]):
                raise ValueError(f"{CONFIG_PATH}.{k}: expected [min, max] in m, found {section[k]!r}")
        grid = CylinderGrid(**{grid_keys[k]: tuple(v) for k, v in section.items() if k in grid_keys})
        return Cylinder3DParams(grid=grid, **{k: v for k, v in section.items() if k in own})


def model_from_config(section: dict) -> "Cylinder3D":
    """The network of a config section: its sizes (:meth:`Cylinder3DParams.from_config`) on the sparse
    backend that ``sparse_backend`` (auto | torch | spconv, default auto) chooses here."""
    return Cylinder3D(Cylinder3DParams.from_config(section), make_backend(section.get("sparse_backend", "auto")))


# ------------------------------------------------------------------------------------ voxel pooling

def voxel_sites(voxels: torch.Tensor, batch_index: torch.Tensor, shape: tuple[int, int, int]
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """(indices [V,4] int64 (b, i, j, k) of the occupied voxels, sorted by linear key; inverse [N]
    int64: each point's row in indices) of voxels [N,3] int64 and batch_index [N] int64."""
    keys = site_keys(torch.cat([batch_index.reshape(-1, 1), voxels], 1).to(torch.int64), shape)
    uniq, inverse = torch.unique(keys, sorted=True, return_inverse=True)
    return keys_to_indices(uniq, shape), inverse


def scatter_max(values: torch.Tensor, inverse: torch.Tensor, n: int) -> torch.Tensor:
    """[n,C] per-row maximum of values [N,C] grouped by inverse [N] int64 in [0, n) (every row hit)."""
    index = inverse.reshape(-1, 1).expand(-1, values.shape[1])
    return values.new_zeros((n, values.shape[1])).scatter_reduce(0, index, values, "amax", include_self=False)


# ------------------------------------------------------------------------------------ U-Net blocks

def _key(level: int, kernel: tuple[int, int, int]) -> str:
    """Indice key of a submanifold conv: one per (resolution level, kernel shape); same sites, same rulebook."""
    return f"L{level}k{''.join(str(k) for k in kernel)}"


class _ConvActBN(nn.Module):
    """Submanifold conv -> LeakyReLU -> BatchNorm1d (the order of the authors' code)."""

    def __init__(self, ops: SparseOps, cin: int, cout: int, kernel: tuple[int, int, int], level: int):
        super().__init__()
        self.conv = ops.SubMConv3d(cin, cout, kernel_size=kernel, bias=False, indice_key=_key(level, kernel))
        self.act = nn.LeakyReLU()
        self.bn = nn.BatchNorm1d(cout)

    def forward(self, x):
        x = self.conv(x)
        return x.replace_feature(self.bn(self.act(x.features)))


K133, K313, K333 = (1, 3, 3), (3, 1, 3), (3, 3, 3)


class ResContextBlock(nn.Module):
    """Two asymmetric branches, 1×3×3 then 3×1×3 and 3×1×3 then 1×3×3, summed."""

    def __init__(self, ops: SparseOps, cin: int, cout: int, level: int):
        super().__init__()
        self.a = nn.Sequential(_ConvActBN(ops, cin, cout, K133, level), _ConvActBN(ops, cout, cout, K313, level))
        self.b = nn.Sequential(_ConvActBN(ops, cin, cout, K313, level), _ConvActBN(ops, cout, cout, K133, level))

    def forward(self, x):
        shortcut, res = self.a(x), self.b(x)
        return res.replace_feature(res.features + shortcut.features)


class ResBlock(nn.Module):
    """Asymmetric residual block (3×1×3 then 1×3×3, plus 1×3×3 then 3×1×3) and a strided 3×3×3
    convolution; returns (pooled, pre-pool output: the skip of the matching UpBlock)."""

    def __init__(self, ops: SparseOps, cin: int, cout: int, level: int, stride: tuple[int, int, int], key: str):
        super().__init__()
        self.a = nn.Sequential(_ConvActBN(ops, cin, cout, K313, level), _ConvActBN(ops, cout, cout, K133, level))
        self.b = nn.Sequential(_ConvActBN(ops, cin, cout, K133, level), _ConvActBN(ops, cout, cout, K313, level))
        self.pool = ops.SparseConv3d(cout, cout, kernel_size=3, stride=stride, padding=1, bias=False, indice_key=key)

    def forward(self, x):
        shortcut, res = self.a(x), self.b(x)
        res = res.replace_feature(res.features + shortcut.features)
        return self.pool(res), res


class UpBlock(nn.Module):
    """3×3×3 conv at the coarse level, inverse of the ResBlock's strided conv, sum with its skip, then
    1×3×3, 3×1×3 and 3×3×3 convolutions at the fine level."""

    def __init__(self, ops: SparseOps, cin: int, cout: int, level: int, key: str):
        super().__init__()
        self.trans = _ConvActBN(ops, cin, cout, K333, level)
        self.up = ops.SparseInverseConv3d(cout, cout, kernel_size=3, indice_key=key, bias=False)
        self.convs = nn.Sequential(_ConvActBN(ops, cout, cout, K133, level - 1),
                                   _ConvActBN(ops, cout, cout, K313, level - 1),
                                   _ConvActBN(ops, cout, cout, K333, level - 1))

    def forward(self, x, skip):
        up = self.up(self.trans(x))
        return self.convs(up.replace_feature(up.features + skip.features))


class ReconBlock(nn.Module):
    """Dimension-decomposition context: sigmoid(BN(3×1×1)) + sigmoid(BN(1×3×1)) + sigmoid(BN(1×1×3)),
    multiplied with the input."""

    def __init__(self, ops: SparseOps, channels: int, level: int):
        super().__init__()
        kernels = ((3, 1, 1), (1, 3, 1), (1, 1, 3))
        self.convs = nn.ModuleList(ops.SubMConv3d(channels, channels, kernel_size=k, bias=False,
                                                  indice_key=_key(level, k)) for k in kernels)
        self.bns = nn.ModuleList(nn.BatchNorm1d(channels) for _ in kernels)

    def forward(self, x):
        gate = sum(torch.sigmoid(bn(conv(x).features)) for conv, bn in zip(self.convs, self.bns))
        return x.replace_feature(gate * x.features)


# ------------------------------------------------------------------------------------ the network

class Cylinder3D(nn.Module):
    """Cylinder3D of the given sizes on sparse backend 'torch' or 'spconv' (see
    :func:`xdmap.learn.sparse.make_backend`)."""

    def __init__(self, params: Cylinder3DParams = Cylinder3DParams(), backend: str = "torch"):
        super().__init__()
        self.params = params
        self.ops = sparse_ops(backend)
        p, ops = params, self.ops
        layers: list[nn.Module] = [nn.BatchNorm1d(N_FEATURES)]
        widths = (N_FEATURES, *p.point_mlp)
        for n, (a, b) in enumerate(zip(widths[:-1], widths[1:])):
            layers.append(nn.Linear(a, b))
            if n < len(p.point_mlp) - 1:
                layers += [nn.BatchNorm1d(b), nn.ReLU()]
        self.point_mlp = nn.Sequential(*layers)
        self.compress = nn.Sequential(nn.Linear(p.point_mlp[-1], p.compress), nn.ReLU())
        ch = [p.init_size * 2 ** d for d in range(p.levels + 1)]  # channels of level d (level 0: init_size)
        self.context = ResContextBlock(ops, p.compress, ch[0], 0)
        self.down = nn.ModuleList(
            ResBlock(ops, ch[d - 1], ch[d], d - 1, (2, 2, 2) if d <= p.height_pool_levels else (2, 2, 1), f"down{d}")
            for d in range(1, p.levels + 1))
        self.up = nn.ModuleList(
            UpBlock(ops, ch[p.levels] if u == p.levels else ch[u + 1], ch[u], u, f"down{u}")
            for u in range(p.levels, 0, -1))
        self.recon = ReconBlock(ops, ch[1], 0)
        self.voxel_logits = ops.SubMConv3d(2 * ch[1], p.n_classes, kernel_size=3, bias=True, indice_key=_key(0, K333))
        self.point_head = nn.Sequential(nn.Linear(2 * ch[1] + p.point_mlp[-1], p.head_hidden),
                                        nn.BatchNorm1d(p.head_hidden), nn.ReLU(), nn.Linear(p.head_hidden, p.n_classes))

    def forward(self, features: torch.Tensor, voxels: torch.Tensor, batch_index: torch.Tensor,
                batch_size: int) -> torch.Tensor:
        """[N, n_classes] float point logits of features [N,9] float32 (:meth:`CylinderGrid.features`),
        voxels [N,3] int64 (:meth:`CylinderGrid.voxelize`) and batch_index [N] int64 in [0, batch_size)."""
        self._check(features, voxels, batch_index, batch_size)
        shape = self.params.grid.shape
        point = self.point_mlp(features)
        indices, inverse = voxel_sites(voxels, batch_index, shape)
        pooled = self.compress(scatter_max(point, inverse, indices.shape[0]))
        x = self.context(self.ops.tensor(pooled, indices, shape, batch_size))
        skips = []
        for block in self.down:
            x, skip = block(x)
            skips.append(skip)
        for block, skip in zip(self.up, reversed(skips)):
            x = block(x, skip)
        fine = torch.cat([self.recon(x).features, x.features], 1)
        voxel_logits = self.voxel_logits(x.replace_feature(fine)).features
        refine = self.point_head(torch.cat([fine[inverse], point], 1))
        return voxel_logits[inverse] + refine

    def _check(self, features, voxels, batch_index, batch_size) -> None:
        n = features.shape[0]
        if features.shape != (n, N_FEATURES) or voxels.shape != (n, 3) or batch_index.shape != (n,):
            raise ValueError(f"Cylinder3D.forward: expected features [N,9], voxels [N,3], batch_index [N], found "
                             f"{tuple(features.shape)}, {tuple(voxels.shape)}, {tuple(batch_index.shape)}")
        top = torch.tensor(self.params.grid.shape, device=voxels.device)
        if n and (bool((voxels < 0).any()) or bool((voxels >= top).any())):
            raise ValueError(f"Cylinder3D.forward: voxels: expected indices in [0, {self.params.grid.shape}), found "
                             f"min {voxels.min(0).values.tolist()} max {voxels.max(0).values.tolist()}")
        if n and (int(batch_index.min()) < 0 or int(batch_index.max()) >= batch_size):
            raise ValueError(f"Cylinder3D.forward: batch_index: expected values in [0, {batch_size}), found "
                             f"[{int(batch_index.min())}, {int(batch_index.max())}]")


def loss(logits: torch.Tensor, point_labels: torch.Tensor, ignore: int = labels.IGNORE) -> torch.Tensor:
    """Scalar Cylinder3D loss of logits [N,C] and labels [N] int64: cross-entropy + Lovász-softmax,
    points labelled ``ignore`` left out; a zero with a gradient when no label is valid."""
    valid = point_labels != ignore
    if not bool(valid.any()):
        return logits.sum() * 0.0
    ce = F.cross_entropy(logits, point_labels, ignore_index=ignore)
    return ce + lovasz_softmax(F.softmax(logits, dim=1), point_labels, ignore=ignore)


def param_count(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
