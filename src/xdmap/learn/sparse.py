"""Sparse 3D convolution in plain torch, with spconv's API, so Cylinder3D trains on a CPU.

A sparse tensor holds features only at active voxel sites. Each site (b, i, j, k) has an int64
linear key ((b * D0 + i) * D1 + j) * D2 + k; a convolution finds, for every kernel offset, the
(input, output) site pairs it joins by looking keys up in the sorted key list with
``torch.searchsorted`` (no Python loop over points). These pairs are its *rulebook*. The forward
pass then loops over the kernel offsets only: gather the inputs of that offset's pairs, multiply
by that offset's [in, out] weight, ``index_add_`` into the outputs. Autograd runs through the
gather, the matmul and the index_add, and on CPU all three are deterministic.

- :class:`SubMConv3d`: submanifold convolution; output sites = input sites, output o sums the
  inputs at o + (t - k // 2) * dilation over kernel offsets t. Equals a dense ``conv3d`` with
  padding ``dilation * (k // 2)`` read at the active sites.
- :class:`SparseConv3d`: regular strided convolution; output o receives input o * stride - padding + t,
  and the output sites are every o some input reaches inside the (D + 2p - k) // s + 1 grid.
- :class:`SparseInverseConv3d`: the transpose of the SparseConv3d with the same ``indice_key``;
  its outputs lie on exactly that convolution's input sites (as spconv's inverse convolution).

Rulebooks live in a dict shared by every tensor derived from one input tensor (one forward pass),
keyed by ``indice_key``, so layers that share a key reuse the site lookup, and an inverse conv
finds the pairs of its downsampling conv. :func:`make_backend` chooses this implementation or
spconv (CUDA only), and :func:`sparse_ops` hands out the matching classes.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Callable, cast

import torch
from torch import nn

BACKENDS = ("auto", "torch", "spconv")


# ------------------------------------------------------------------------------------ the tensor

@dataclass(eq=False)
class SparseTensor:
    """features [N,C] float at the active sites; indices [N,4] int64 (batch, i, j, k), each row
    unique; spatial_shape (D0, D1, D2) voxels; batch_size B; cache: rulebooks by indice_key,
    shared with every tensor a convolution or replace_feature derives from this one."""

    features: torch.Tensor
    indices: torch.Tensor
    spatial_shape: tuple[int, int, int]
    batch_size: int
    cache: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        self.spatial_shape = tuple(int(s) for s in self.spatial_shape)
        if self.indices.dtype != torch.int64 or self.indices.ndim != 2 or self.indices.shape[1] != 4:
            raise ValueError(f"SparseTensor indices: expected [N,4] int64, found {tuple(self.indices.shape)} "
                             f"{self.indices.dtype}")
        if self.features.ndim != 2 or self.features.shape[0] != self.indices.shape[0]:
            raise ValueError(f"SparseTensor features: expected [{self.indices.shape[0]},C], "
                             f"found {tuple(self.features.shape)}")

    def replace_feature(self, features: torch.Tensor) -> "SparseTensor":
        """The same sites (and rulebook cache) with new features [N,C']."""
        return SparseTensor(features, self.indices, self.spatial_shape, self.batch_size, self.cache)

    def dense(self) -> torch.Tensor:
        """[B,C,D0,D1,D2] features with zeros at inactive sites (differentiable; for tests)."""
        out = self.features.new_zeros((self.batch_size, *self.spatial_shape, self.features.shape[1]))
        b, i, j, k = self.indices.unbind(1)
        out = out.index_put((b, i, j, k), self.features)
        return out.permute(0, 4, 1, 2, 3).contiguous()


def site_keys(indices: torch.Tensor, shape: tuple[int, int, int]) -> torch.Tensor:
    """[N] int64 linear keys ((b * D0 + i) * D1 + j) * D2 + k of indices [N,4] int64 (b, i, j, k)."""
    d0, d1, d2 = shape
    return ((indices[:, 0] * d0 + indices[:, 1]) * d1 + indices[:, 2]) * d2 + indices[:, 3]


def keys_to_indices(keys: torch.Tensor, shape: tuple[int, int, int]) -> torch.Tensor:
    """[N,4] int64 (b, i, j, k) of linear keys [N] int64 (the inverse of :func:`site_keys`)."""
    d0, d1, d2 = shape
    k = keys % d2
    rest = keys // d2
    j = rest % d1
    rest = rest // d1
    return torch.stack([rest // d0, rest % d0, j, k], 1)


def _triple(v, name: str) -> tuple[int, int, int]:
    t = tuple(int(x) for x in v) if isinstance(v, (tuple, list)) else (int(v),) * 3
    if len(t) != 3:
        raise ValueError(f"{name}: expected an int or 3 ints, found {v!r}")
    return t


def _offsets(kernel: tuple[int, int, int], device) -> torch.Tensor:
    """[K,3] int64 kernel offsets (0..k-1 per axis), row-major: the order of a dense kernel's flattening."""
    return torch.tensor(list(itertools.product(*(range(k) for k in kernel))), dtype=torch.int64,
                        device=device).reshape(-1, 3)


# ------------------------------------------------------------------------------------ rulebooks

@dataclass(frozen=True, eq=False)
class Rulebook:
    """Per kernel offset t: pairs[t] = (input rows [P_t] int64, output rows [P_t] int64); n_out output sites."""

    pairs: tuple[tuple[torch.Tensor, torch.Tensor], ...]
    n_out: int


def _submanifold_rulebook(indices: torch.Tensor, shape: tuple[int, int, int], kernel: tuple[int, int, int],
                          dilation: tuple[int, int, int]) -> Rulebook:
    """Pairs (neighbour row, site row) of every offset: site o and the site at o + (t - k // 2) * dilation."""
    n = indices.shape[0]
    keys = site_keys(indices, shape)
    sorted_keys, order = torch.sort(keys)
    dev = indices.device
    shift = (_offsets(kernel, dev) - torch.tensor([k // 2 for k in kernel], device=dev)) \
        * torch.tensor(dilation, device=dev)  # [K,3] voxels
    nb = indices[None, :, 1:] + shift[:, None, :]  # [K,N,3]
    inside = ((nb >= 0) & (nb < torch.tensor(shape, device=dev))).all(-1)  # [K,N]
    d0, d1, d2 = shape
    delta = (shift[:, 0] * d1 + shift[:, 1]) * d2 + shift[:, 2]  # [K] key step of each offset
    nb_keys = keys[None, :] + delta[:, None]
    pos = torch.searchsorted(sorted_keys, nb_keys).clamp_max(max(n - 1, 0))
    found = inside & (sorted_keys[pos] == nb_keys) if n else inside
    rows = torch.arange(n, device=dev)
    pairs = tuple((order[pos[t][found[t]]], rows[found[t]]) for t in range(shift.shape[0]))
    return Rulebook(pairs, n)


def _strided_rulebook(indices: torch.Tensor, shape: tuple[int, int, int], kernel: tuple[int, int, int],
                      stride: tuple[int, int, int], padding: tuple[int, int, int]
                      ) -> tuple[Rulebook, torch.Tensor, tuple[int, int, int]]:
    """(rulebook, output indices [M,4] int64 sorted by key, output shape)."""
    dev = indices.device
    out_shape = cast(tuple[int, int, int],
                     tuple((d + 2 * p - k) // s + 1 for d, p, k, s in zip(shape, padding, kernel, stride)))
    if min(out_shape) < 1:
        raise ValueError(f"SparseConv3d: a grid of {shape} voxels is too small for kernel {kernel}, stride {stride}, "
                         f"padding {padding} (output grid {out_shape})")
    offs = _offsets(kernel, dev)  # [K,3]
    s = torch.tensor(stride, device=dev)
    num = indices[None, :, 1:] + torch.tensor(padding, device=dev) - offs[:, None, :]  # [K,N,3] = o * s
    o = torch.div(num, s, rounding_mode="floor")
    ok = ((num - o * s) == 0).all(-1) & (o >= 0).all(-1) & (o < torch.tensor(out_shape, device=dev)).all(-1)
    batch = indices[:, 0].expand(offs.shape[0], -1)
    out_keys = site_keys(torch.cat([batch[ok][:, None], o[ok]], 1), out_shape)
    uniq, inverse = torch.unique(out_keys, sorted=True, return_inverse=True)
    which_t, which_in = ok.nonzero(as_tuple=True)  # row-major over [K,N], the order of out_keys
    pairs = []
    for t in range(offs.shape[0]):
        sel = which_t == t
        pairs.append((which_in[sel], inverse[sel]))
    return Rulebook(tuple(pairs), int(uniq.shape[0])), keys_to_indices(uniq, out_shape), out_shape


def _apply(features: torch.Tensor, weight: torch.Tensor, book: Rulebook, centre: int | None) -> torch.Tensor:
    """[n_out, C_out] sum over offsets t of features[in_t] @ weight[t], scattered to out_t.
    ``centre``: the offset whose pairs are the identity (submanifold), done as one plain matmul."""
    if centre is not None:
        out = features @ weight[centre]
    else:
        out = features.new_zeros((book.n_out, weight.shape[2]))
    for t, (src, dst) in enumerate(book.pairs):
        if t == centre or src.numel() == 0:
            continue
        out.index_add_(0, dst, features.index_select(0, src) @ weight[t])
    return out


# ------------------------------------------------------------------------------------ layers

class _SparseConvBase(nn.Module):
    """Weight [K, in, out] (K = kd * kh * kw, offsets row-major), initialised as nn.Conv3d's
    (kaiming uniform, a = sqrt(5)); optional bias [out] likewise."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size, bias: bool, indice_key: str | None):
        super().__init__()
        self.in_channels, self.out_channels = int(in_channels), int(out_channels)
        self.kernel_size = _triple(kernel_size, f"{type(self).__name__} kernel_size")
        self.indice_key = indice_key
        dense = torch.empty(self.out_channels, self.in_channels, *self.kernel_size)
        nn.init.kaiming_uniform_(dense, a=math.sqrt(5))
        self.weight = nn.Parameter(dense.flatten(2).permute(2, 1, 0).contiguous())
        if bias:
            bound = 1.0 / math.sqrt(self.in_channels * math.prod(self.kernel_size))
            self.bias = nn.Parameter(torch.empty(self.out_channels).uniform_(-bound, bound))
        else:
            self.register_parameter("bias", None)

    def dense_weight(self) -> torch.Tensor:
        """[out, in, kd, kh, kw]: this layer's weight in nn.Conv3d's layout (for tests and export)."""
        return self.weight.permute(2, 1, 0).reshape(self.out_channels, self.in_channels, *self.kernel_size)

    def _check(self, x: SparseTensor) -> None:
        if x.features.shape[1] != self.in_channels:
            raise ValueError(f"{type(self).__name__}({self.indice_key!r}): expected {self.in_channels} input "
                             f"channels, found {x.features.shape[1]}")

    def _out(self, x: SparseTensor, features: torch.Tensor, indices: torch.Tensor, shape) -> SparseTensor:
        if self.bias is not None:
            features = features + self.bias
        return SparseTensor(features, indices, shape, x.batch_size, x.cache)

    def extra_repr(self) -> str:
        return (f"{self.in_channels}, {self.out_channels}, kernel_size={self.kernel_size}, "
                f"bias={self.bias is not None}, indice_key={self.indice_key!r}")


class SubMConv3d(_SparseConvBase):
    """Submanifold convolution: outputs on the input sites. kernel_size: odd int or 3 odd ints;
    dilation: int or 3 ints. Its rulebook is cached under (indice_key, kernel, dilation): a named key
    trusts that its layers act on the same sites (as spconv does), an unnamed one (None) checks it."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size, dilation=1, bias: bool = False,
                 indice_key: str | None = None):
        super().__init__(in_channels, out_channels, kernel_size, bias, indice_key)
        if any(k % 2 == 0 for k in self.kernel_size):
            raise ValueError(f"SubMConv3d kernel_size: expected odd sizes, found {self.kernel_size}")
        self.dilation = _triple(dilation, "SubMConv3d dilation")
        self.centre = int(sum(k // 2 * math.prod(self.kernel_size[a + 1:]) for a, k in enumerate(self.kernel_size)))

    def forward(self, x: SparseTensor) -> SparseTensor:
        self._check(x)
        key = ("subm", self.indice_key, self.kernel_size, self.dilation)
        entry = x.cache.get(key)
        if entry is not None and entry[0] is not x.indices:
            if self.indice_key is None:
                entry = None  # unnamed: a rulebook is reused on the very same sites only
            elif entry[0].shape != x.indices.shape or entry[1] != x.spatial_shape:
                raise ValueError(f"SubMConv3d indice_key {self.indice_key!r}: its cached rulebook is of "
                                 f"{entry[0].shape[0]} sites in {entry[1]}, this input has {x.indices.shape[0]} "
                                 f"in {x.spatial_shape}; layers that share a key must act on the same sites")
        if entry is None:
            entry = (x.indices, x.spatial_shape,
                     _submanifold_rulebook(x.indices, x.spatial_shape, self.kernel_size, self.dilation))
            x.cache[key] = entry
        book = entry[2]
        return self._out(x, _apply(x.features, self.weight, book, self.centre), x.indices, x.spatial_shape)


class SparseConv3d(_SparseConvBase):
    """Strided sparse convolution (downsampling). Stores its rulebook, the input's indices and shape
    under ``indice_key`` for the :class:`SparseInverseConv3d` of the same key."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size=3, stride=1, padding=0, bias: bool = False,
                 indice_key: str | None = None):
        super().__init__(in_channels, out_channels, kernel_size, bias, indice_key)
        self.stride = _triple(stride, "SparseConv3d stride")
        self.padding = _triple(padding, "SparseConv3d padding")

    def forward(self, x: SparseTensor) -> SparseTensor:
        self._check(x)
        book, out_indices, out_shape = _strided_rulebook(x.indices, x.spatial_shape, self.kernel_size, self.stride,
                                                         self.padding)
        if self.indice_key is not None:
            x.cache[("down", self.indice_key)] = (book, x.indices, x.spatial_shape, self.kernel_size)
        return self._out(x, _apply(x.features, self.weight, book, None), out_indices, out_shape)


class SparseInverseConv3d(_SparseConvBase):
    """Transpose of the SparseConv3d that ran with ``indice_key`` in this forward pass: outputs on
    exactly that convolution's input sites, in their order."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size, indice_key: str, bias: bool = False):
        super().__init__(in_channels, out_channels, kernel_size, bias, indice_key)

    def forward(self, x: SparseTensor) -> SparseTensor:
        self._check(x)
        entry = x.cache.get(("down", self.indice_key))
        if entry is None:
            raise ValueError(f"SparseInverseConv3d indice_key {self.indice_key!r}: no SparseConv3d with that key ran "
                             f"on this tensor's forward pass")
        book, indices, shape, kernel = entry
        if kernel != self.kernel_size or book.n_out != x.indices.shape[0]:
            raise ValueError(f"SparseInverseConv3d indice_key {self.indice_key!r}: expected the kernel {kernel} and "
                             f"{book.n_out} sites of its SparseConv3d, found {self.kernel_size} and "
                             f"{x.indices.shape[0]}")
        transposed = Rulebook(tuple((dst, src) for src, dst in book.pairs), int(indices.shape[0]))
        return self._out(x, _apply(x.features, self.weight, transposed, None), indices, shape)


# ------------------------------------------------------------------------------------ backends

def make_backend(name: str = "auto") -> str:
    """'torch' or 'spconv' for config ``training.semantic3d.model.sparse_backend`` (auto | torch | spconv):
    auto takes spconv only where ``spconv.pytorch`` imports and CUDA is available."""
    if name not in BACKENDS:
        raise ValueError(f"training.semantic3d.model.sparse_backend: expected one of {BACKENDS}, found {name!r}")
    if name == "torch":
        return "torch"
    problem = _spconv_problem()
    if name == "spconv" and problem:
        raise ValueError(f"training.semantic3d.model.sparse_backend: expected 'spconv' to be usable (spconv.pytorch "
                         f"importable and CUDA available), found {problem}")
    return "torch" if problem else "spconv"


def _spconv_problem() -> str:
    """'' where spconv can run here, else what is missing."""
    try:
        import spconv.pytorch  # noqa: F401
    except ImportError as err:
        return f"spconv.pytorch does not import ({err})"
    if not torch.cuda.is_available():
        return "no CUDA device (torch.cuda.is_available() is False)"
    return ""


@dataclass(frozen=True)
class SparseOps:
    """A backend's layer factories, called with the arguments of the classes above: SubMConv3d(in, out,
    kernel_size, dilation=1, bias=False, indice_key=None), SparseConv3d(in, out, kernel_size, stride, padding,
    bias=False, indice_key=None), SparseInverseConv3d(in, out, kernel_size, indice_key, bias=False); and
    tensor(features [N,C] float, indices [N,4] int64, spatial_shape, batch_size)."""

    name: str
    SubMConv3d: Callable[..., nn.Module]
    SparseConv3d: Callable[..., nn.Module]
    SparseInverseConv3d: Callable[..., nn.Module]
    tensor: Callable


def sparse_ops(backend: str) -> SparseOps:
    """The layers of backend 'torch' or 'spconv' (as returned by :func:`make_backend`)."""
    if backend == "torch":
        return SparseOps("torch", SubMConv3d, SparseConv3d, SparseInverseConv3d, SparseTensor)
    if backend == "spconv":
        return _spconv_ops()
    raise ValueError(f"sparse backend: expected 'torch' or 'spconv' (see make_backend), found {backend!r}")


def _spconv_ops() -> SparseOps:
    """spconv's classes behind this module's signatures (CUDA only; no test reaches it on a CPU machine)."""
    import spconv.pytorch as spconv  # only reached after make_backend found it usable

    def subm(in_channels, out_channels, kernel_size, dilation=1, bias=False, indice_key=None):
        k, d = _triple(kernel_size, "kernel_size"), _triple(dilation, "dilation")
        padding = tuple(a // 2 * b for a, b in zip(k, d))
        return spconv.SubMConv3d(in_channels, out_channels, k, stride=1, padding=padding, dilation=d, bias=bias,
                                 indice_key=indice_key)

    def tensor(features, indices, spatial_shape, batch_size):
        return spconv.SparseConvTensor(features, indices.int(), list(spatial_shape), batch_size)

    return SparseOps("spconv", subm, spconv.SparseConv3d, spconv.SparseInverseConv3d, tensor)
