"""Cylinder3D with known answers: the plain-torch sparse convolutions against dense conv3d /
conv_transpose3d, the cylindrical partition against hand-computed bins, Lovász-softmax against a
hand-computed extension, the voxel scatter-max, and a tiny network overfitting one synthetic scan."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from xdmap.learn import sparse
from xdmap.learn.cylinder3d import (Cylinder3D, Cylinder3DParams, CylinderGrid, loss, model_from_config, param_count,
                                    scatter_max, voxel_sites)
from xdmap.learn.lovasz import lovasz_softmax
from xdmap.learn.sparse import SparseConv3d, SparseInverseConv3d, SparseTensor, SubMConv3d

torch.set_num_threads(1)

SHAPE = (9, 10, 7)
BATCH = 2


def random_sparse(n_sites: int = 300, channels: int = 3, seed: int = 0) -> SparseTensor:
    """A sparse tensor of ``n_sites`` distinct random sites of a 2 x 9 x 10 x 7 grid, features N(0, 1)."""
    g = torch.Generator().manual_seed(seed)
    total = BATCH * math.prod(SHAPE)
    keys = torch.randperm(total, generator=g)[:n_sites]
    indices = sparse.keys_to_indices(keys, SHAPE)
    features = torch.randn(n_sites, channels, generator=g).requires_grad_(True)
    return SparseTensor(features, indices, SHAPE, BATCH)


def at_sites(dense: torch.Tensor, indices: torch.Tensor) -> torch.Tensor:
    """[N,C] of dense [B,C,D0,D1,D2] read at indices [N,4]."""
    b, i, j, k = indices.unbind(1)
    return dense.permute(0, 2, 3, 4, 1)[b, i, j, k]


def grads(out: torch.Tensor, upstream: torch.Tensor, wrt: list[torch.Tensor]) -> tuple[torch.Tensor, ...]:
    return torch.autograd.grad((out * upstream).sum(), wrt)


# ------------------------------------------------------------------------------------ sparse == dense

@pytest.mark.parametrize("kernel, dilation", [(3, 1), ((1, 3, 3), 1), ((3, 1, 3), 1), ((3, 1, 1), 1), (3, 2)])
def test_submanifold_equals_dense_conv_at_active_sites(kernel, dilation):
    torch.manual_seed(1)
    x = random_sparse()
    conv = SubMConv3d(3, 4, kernel, dilation=dilation, bias=True)
    out = conv(x)
    assert torch.equal(out.indices, x.indices)
    k = sparse._triple(kernel, "k")
    ref = at_sites(F.conv3d(x.dense(), conv.dense_weight(), conv.bias, padding=tuple(dilation * (a // 2) for a in k),
                            dilation=dilation), x.indices)
    torch.testing.assert_close(out.features, ref, atol=1e-5, rtol=1e-5)
    g = torch.randn_like(ref)
    for got, want in zip(grads(out.features, g, [x.features, conv.weight, conv.bias]),
                         grads(ref, g, [x.features, conv.weight, conv.bias])):
        torch.testing.assert_close(got, want, atol=1e-4, rtol=1e-4)


def test_layers_sharing_a_key_reuse_one_rulebook():
    x = random_sparse()
    a, b = SubMConv3d(3, 3, (1, 3, 3), indice_key="k"), SubMConv3d(3, 3, (1, 3, 3), indice_key="k")
    y = a(x)
    book = x.cache[("subm", "k", (1, 3, 3), (1, 1, 1))][2]
    b(y)
    assert y.cache is x.cache and x.cache[("subm", "k", (1, 3, 3), (1, 1, 1))][2] is book
    with pytest.raises(ValueError, match="layers that share a key must act on the same sites"):
        a(SparseTensor(x.features[:10], x.indices[:10], SHAPE, BATCH, x.cache))


@pytest.mark.parametrize("kernel, stride, padding", [(3, 2, 1), (3, (2, 2, 1), 1), ((1, 3, 3), (1, 2, 2), (0, 1, 1)),
                                                     (2, 2, 0)])
def test_strided_conv_equals_dense_conv_on_its_support(kernel, stride, padding):
    torch.manual_seed(2)
    x = random_sparse(n_sites=120)
    conv = SparseConv3d(3, 4, kernel, stride=stride, padding=padding)
    out = conv(x)
    dense = F.conv3d(x.dense(), conv.dense_weight(), stride=stride, padding=padding)
    assert out.spatial_shape == tuple(dense.shape[2:])
    occupancy = (x.dense().abs().sum(1, keepdim=True) > 0).float()
    support = F.conv3d(occupancy, torch.ones(1, 1, *conv.kernel_size), stride=stride, padding=padding)[:, 0] > 0
    assert sorted(map(tuple, out.indices.tolist())) == sorted(map(tuple, support.nonzero().tolist()))
    ref = at_sites(dense, out.indices)
    torch.testing.assert_close(out.features, ref, atol=1e-5, rtol=1e-5)
    g = torch.randn_like(ref)
    for got, want in zip(grads(out.features, g, [x.features, conv.weight]), grads(ref, g, [x.features, conv.weight])):
        torch.testing.assert_close(got, want, atol=1e-4, rtol=1e-4)


@pytest.mark.parametrize("stride", [2, (2, 2, 1)])
def test_inverse_conv_equals_transposed_conv_at_the_input_sites(stride):
    torch.manual_seed(3)
    x = random_sparse(n_sites=200)
    down = SparseConv3d(3, 4, 3, stride=stride, padding=1, indice_key="d")
    up = SparseInverseConv3d(4, 3, 3, indice_key="d")
    y = down(x)
    y = y.replace_feature(y.features.detach().requires_grad_(True))  # the inverse conv alone
    z = up(y)
    assert torch.equal(z.indices, x.indices) and z.spatial_shape == SHAPE
    s = sparse._triple(stride, "s")
    extra = tuple(d - ((o - 1) * st - 2 + 3) for d, o, st in zip(SHAPE, y.spatial_shape, s))
    w = up.weight.permute(1, 2, 0).reshape(4, 3, 3, 3, 3)  # conv_transpose3d's [in, out, k, k, k]
    dense = F.conv_transpose3d(y.dense(), w, stride=stride, padding=1, output_padding=extra)
    ref = at_sites(dense, x.indices)
    torch.testing.assert_close(z.features, ref, atol=1e-5, rtol=1e-5)
    g = torch.randn_like(ref)
    for got, want in zip(grads(z.features, g, [y.features, up.weight]), grads(ref, g, [y.features, up.weight])):
        torch.testing.assert_close(got, want, atol=1e-4, rtol=1e-4)


def test_inverse_conv_without_its_downsampling_conv_is_refused():
    with pytest.raises(ValueError, match="no SparseConv3d with that key"):
        SparseInverseConv3d(3, 3, 3, indice_key="nowhere")(random_sparse())


def test_backend_chooser():
    assert sparse.make_backend("torch") == "torch"
    try:
        import spconv.pytorch  # noqa: F401
        usable = torch.cuda.is_available()
    except ImportError:
        usable = False
    assert sparse.make_backend("auto") == ("spconv" if usable else "torch")
    if not usable:
        with pytest.raises(ValueError, match=r"training\.semantic3d\.model\.sparse_backend: expected 'spconv'"):
            sparse.make_backend("spconv")
    with pytest.raises(ValueError, match="sparse_backend: expected one of"):
        sparse.make_backend("minkowski")


# ------------------------------------------------------------------------------------ partition

# 10 x 8 x 7 bins: rho 1 m wide from 0 m, phi pi/4 rad wide from -pi, z 1 m wide from -2 m.
GRID = CylinderGrid(shape=(10, 8, 7), rho_m=(0.0, 10.0), z_m=(-2.0, 5.0))
CASES = [
    # (x, y, z) m                  -> (i_rho, i_phi, i_z); phi bin = floor((phi + pi) / (pi / 4))
    ((3.5, 0.0, 0.5), (3, 4, 2)),      # rho 3.5; phi 0 -> 4.0; z 2.5 above min
    ((1.0, 2.0, -1.2), (2, 5, 0)),     # rho 2.236; phi atan2(2, 1) = 1.107 -> 5.41; z 0.8 above min
    ((-1.0, -2.0, 0.3), (2, 1, 2)),    # phi atan2(-2, -1) = -2.034 -> 1.41
    ((0.0, 0.0, 0.3), (0, 4, 2)),      # the origin: rho 0, atan2(0, 0) = 0
    ((-5.0, 0.0, 0.3), (5, 7, 2)),     # the seam: phi = pi -> 8.0, into the last bin
    ((-5.0, 1e-6, 0.3), (5, 7, 2)),    # phi = pi - 2e-7 -> 7.9999998
    ((-5.0, -1e-6, 0.3), (5, 0, 2)),   # phi = -pi + 2e-7 -> 2.5e-7
    ((10.0, 0.0, 0.3), (9, 4, 2)),     # rho = max -> 10, clipped into the last bin
    ((0.5, -15.0, 0.3), (9, 2, 2)),    # rho 15.008 beyond max; phi -1.537 -> 2.04
    ((3.5, 0.0, -7.0), (3, 4, 0)),     # z below min
    ((3.5, 0.0, 12.0), (3, 4, 6)),     # z above max
    ((3.5, 0.0, 5.0), (3, 4, 6)),      # z = max -> 7, into the last bin
]


def test_cylindrical_partition_against_hand_computed_bins():
    xyz = np.array([c[0] for c in CASES], np.float32)
    want = np.array([c[1] for c in CASES], np.int64)
    got = GRID.voxelize(xyz)
    assert isinstance(got, np.ndarray) and got.dtype == np.int64
    np.testing.assert_array_equal(got, want)
    got_torch = GRID.voxelize(torch.from_numpy(xyz))
    assert got_torch.dtype == torch.int64 and torch.equal(got_torch, torch.from_numpy(want))


def test_point_features_are_offsets_from_the_voxel_centre_then_raw_coordinates():
    f = GRID.features(np.array([[3.5, 0.0, 0.5], [-5.0, 0.0, 9.0]]), np.array([0.25, 0.75]))
    assert f.dtype == np.float32 and f.shape == (2, 9)
    # voxel (3, 4, 2): centre rho 3.5, phi -pi + 4.5 * pi / 4 = pi / 8, z -2 + 2.5 = 0.5
    np.testing.assert_allclose(f[0], [0.0, -math.pi / 8, 0.0, 3.5, 0.0, 0.5, 3.5, 0.0, 0.25], atol=1e-6)
    # voxel (5, 7, 6) (z clipped): centre rho 5.5, phi -pi + 7.5 * pi / 4 = 7 pi / 8, z 4.5; unclipped offsets
    np.testing.assert_allclose(f[1], [-0.5, math.pi / 8, 4.5, 5.0, math.pi, 9.0, -5.0, 0.0, 0.75], atol=1e-6)


def test_params_from_config_rejects_unknown_keys():
    p = Cylinder3DParams.from_config({"grid": [24, 32, 8], "rho_m": [0, 30], "init_size": 8, "point_mlp": [16, 32]})
    assert p.grid == CylinderGrid((24, 32, 8), (0.0, 30.0)) and p.init_size == 8 and p.point_mlp == (16, 32)
    model = model_from_config({"grid": [24, 32, 8], "init_size": 4, "levels": 2, "sparse_backend": "torch"})
    assert model.params.init_size == 4 and model.ops.name == "torch"
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['init_sise'\]"):
        Cylinder3DParams.from_config({"init_sise": 8})
    with pytest.raises(ValueError, match=r"training\.semantic3d\.model\.grid: expected 3 positive ints"):
        Cylinder3DParams.from_config({"grid": [24, 32]})


# ------------------------------------------------------------------------------------ Lovász

def test_lovasz_softmax_against_a_hand_computed_extension():
    # labels (1, 0, 1); p(class 1) = (0.9, 0.4, 0.3).
    # class 1: fg (1, 0, 1), errors |fg - p| = (0.1, 0.4, 0.7); descending order: points 2, 1, 0 with
    #   fg (1, 0, 1), G = 2. intersection G - cumsum(fg) = (1, 1, 0), union G + cumsum(1 - fg) = (2, 3, 3),
    #   J = 1 - I/U = (1/2, 2/3, 1), gradient (1/2, 1/6, 1/3); loss 0.7/2 + 0.4/6 + 0.1/3 = 0.45.
    # class 0: fg (0, 1, 0), errors (0.1, 0.4, 0.7); order 2, 1, 0 with fg (0, 1, 0), G = 1:
    #   I = (1, 0, 0), U = (2, 2, 3), J = (1/2, 1, 1), gradient (1/2, 1/2, 0); loss 0.35 + 0.2 = 0.55.
    # mean over the two present classes: 0.5.
    p1 = torch.tensor([0.9, 0.4, 0.3], dtype=torch.float64)
    probs = torch.stack([1 - p1, p1], 1)
    y = torch.tensor([1, 0, 1])
    assert lovasz_softmax(probs, y).item() == pytest.approx(0.5, abs=1e-12)
    assert lovasz_softmax(probs, y, classes=[1]).item() == pytest.approx(0.45, abs=1e-12)
    # ignored points (label 255) with any probabilities change nothing
    probs_ignored = torch.cat([probs, torch.tensor([[0.99, 0.01], [0.2, 0.8]], dtype=torch.float64)])
    y_ignored = torch.tensor([1, 0, 1, 255, 255])
    assert lovasz_softmax(probs_ignored, y_ignored).item() == pytest.approx(0.5, abs=1e-12)
    # a perfect prediction costs nothing; with no valid point the loss is a zero that has a gradient
    assert lovasz_softmax(F.one_hot(y, 2).double(), y).item() == 0.0
    probs_grad = probs.clone().requires_grad_(True)
    zero = lovasz_softmax(probs_grad, torch.full((3,), 255))
    zero.backward()
    assert zero.item() == 0.0 and probs_grad.grad is not None


def test_loss_ignores_255_and_is_zero_with_a_gradient_without_labels():
    logits = torch.randn(5, 4, requires_grad=True)
    y = torch.tensor([0, 1, 2, 3, 1])
    y_ignored = torch.tensor([0, 1, 2, 3, 1, 255, 255])
    extra = torch.cat([logits, torch.randn(2, 4)])
    assert loss(extra, y_ignored).item() == pytest.approx(loss(logits, y).item(), abs=1e-6)
    zero = loss(logits, torch.full((5,), 255))
    zero.backward()
    assert zero.item() == 0.0 and logits.grad is not None


# ------------------------------------------------------------------------------------ scatter-max

def test_voxel_feature_is_the_max_of_its_points_features():
    voxels = torch.tensor([[1, 2, 3], [0, 0, 0], [1, 2, 3], [1, 2, 3]])
    batch = torch.tensor([0, 0, 0, 1])
    indices, inverse = voxel_sites(voxels, batch, (4, 4, 4))
    assert indices.tolist() == [[0, 0, 0, 0], [0, 1, 2, 3], [1, 1, 2, 3]]  # sorted by (b, i, j, k)
    assert inverse.tolist() == [1, 0, 1, 2]
    point = torch.tensor([[1.0, -5.0], [2.0, 2.0], [3.0, -7.0], [-1.0, -1.0]], requires_grad=True)
    pooled = scatter_max(point, inverse, 3)
    # row 0: point 1 alone; row 1: max of points 0 and 2 per channel; row 2: point 3 alone (negative, no 0 floor)
    assert pooled.tolist() == [[2.0, 2.0], [3.0, -5.0], [-1.0, -1.0]]
    pooled.sum().backward()
    assert point.grad.tolist() == [[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [1.0, 1.0]]  # only the maxima get gradient


# ------------------------------------------------------------------------------------ the network

def synthetic_scan(seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(xyz [N,3] float32 m, intensity [N] float32, labels [N] int64) of one LiDAR-frame scan: ground
    at z = -1.9 m (background), a 0.12 m-radius pole, a 0.7 m sign plate, a traffic-light cluster,
    and points labelled 255 scattered through the air."""
    rng = np.random.default_rng(seed)

    def at(rho, deg):
        return rho * math.cos(math.radians(deg)), rho * math.sin(math.radians(deg))

    rho, phi = rng.uniform(2.0, 20.0, 2000), rng.uniform(-math.pi, math.pi, 2000)
    ground = np.c_[rho * np.cos(phi), rho * np.sin(phi), rng.normal(-1.9, 0.02, 2000)]
    px, py = at(7.0, 30.0)
    a, h = rng.uniform(0, 2 * math.pi, 400), rng.uniform(-1.6, 3.5, 400)
    pole = np.c_[px + 0.12 * np.cos(a), py + 0.12 * np.sin(a), h]
    sx, sy = at(10.0, -60.0)
    t = rng.uniform(-0.35, 0.35, 250)
    tangent = np.array([math.sin(math.radians(60.0)), math.cos(math.radians(60.0))])  # perpendicular to the ray
    sign = np.c_[sx + t * tangent[0], sy + t * tangent[1], rng.uniform(1.0, 1.7, 250)]
    lx, ly = at(8.0, 135.0)
    light = np.c_[lx + rng.uniform(-0.15, 0.15, 200), ly + rng.uniform(-0.15, 0.15, 200), rng.uniform(2.5, 3.3, 200)]
    air = np.c_[rng.uniform(-15, 15, 150), rng.uniform(-15, 15, 150), rng.uniform(-1, 4, 150)]
    xyz = np.concatenate([ground, pole, sign, light, air]).astype(np.float32)
    intensity = np.concatenate([np.full(2000, 0.15), np.full(400, 0.35), np.full(250, 0.9), np.full(200, 0.3),
                                rng.uniform(0, 1, 150)]).astype(np.float32)
    y = np.concatenate([np.zeros(2000), np.ones(400), np.full(250, 3), np.full(200, 2), np.full(150, 255)])
    return xyz, intensity, y.astype(np.int64)


TINY = Cylinder3DParams(grid=CylinderGrid((24, 32, 8), (0.0, 24.0), (-3.0, 5.0)), init_size=8,
                        point_mlp=(32, 64, 64), compress=16, levels=2, head_hidden=32)


def scan_inputs(params: Cylinder3DParams):
    xyz, intensity, y = synthetic_scan()
    f = torch.from_numpy(params.grid.features(xyz, intensity))
    v = torch.from_numpy(params.grid.voxelize(xyz))
    return f, v, torch.zeros(len(y), dtype=torch.int64), torch.from_numpy(y)


def iou(pred: torch.Tensor, y: torch.Tensor, c: int) -> float:
    valid = y != 255
    p, t = pred[valid] == c, y[valid] == c
    return (p & t).sum().item() / max((p | t).sum().item(), 1)


def test_forward_is_deterministic_for_a_seed():
    f, v, b, _ = scan_inputs(TINY)
    outs = []
    for _ in range(2):
        torch.manual_seed(7)
        outs.append(Cylinder3D(TINY)(f, v, b, 1))
    assert outs[0].shape == (len(f), 4) and torch.equal(outs[0], outs[1])


def test_tiny_cylinder3d_overfits_one_scan():
    f, v, b, y = scan_inputs(TINY)
    torch.manual_seed(0)
    model = Cylinder3D(TINY)
    assert param_count(model) > 0
    opt = torch.optim.AdamW(model.parameters(), lr=5e-3, weight_decay=0.01)
    for step in range(200):
        model.train()
        opt.zero_grad()
        loss(model(f, v, b, 1), y).backward()
        opt.step()
        if step % 10 == 9:
            model.eval()
            with torch.no_grad():
                pred = model(f, v, b, 1).argmax(1)
            ious = [iou(pred, y, c) for c in (1, 2, 3)]
            if min(ious) > 0.9:
                break
    assert min(ious) > 0.9, f"IoU pole, light, sign after {step + 1} steps: {ious}"


def test_four_level_network_reaches_every_parameter():
    params = Cylinder3DParams(grid=CylinderGrid((32, 32, 16), (0.0, 24.0), (-3.0, 5.0)), init_size=4,
                              point_mlp=(16, 32), levels=4, head_hidden=16)
    f, v, b, y = scan_inputs(params)
    torch.manual_seed(0)
    model = Cylinder3D(params)
    out = model(f, v, b, 1)
    assert out.shape == (len(f), 4)
    loss(out, y).backward()
    assert [n for n, p in model.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0] == []
