"""The base of every figure: matplotlib without a display, PNGs written atomically, the label
classes' colours and the range-image label overlays (the paper's Fig. 4). Imports no stage of
the workflow, so any floor may draw with it."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from xdmap import io, labels  # noqa: E402

__all__ = ["Figure", "class_colour", "label_overlays", "plt", "save"]


def save(fig: Figure, path: str | Path) -> None:
    """Write the figure as PNG (atomically) and close it."""
    with io.atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)


def class_colour(label: int) -> np.ndarray:
    """[3] float RGB in [0, 1] of a label class (xdmap.labels)."""
    return np.array(labels.CLASSES[label][1]) / 255.0


def _colourise(semantic: np.ndarray) -> np.ndarray:
    rgb = np.zeros(semantic.shape + (3,), np.float32)
    for c in labels.CLASSES:
        rgb[semantic == c] = class_colour(c)
    return rgb


def label_overlays(range_image: np.ndarray, rendered: dict[str, np.ndarray], frame: int) -> Figure:
    """Range-image labels of one frame (the paper's Fig. 4): the range image, then each variant's
    semantic labels over it (grey: ignore, outside a baseline's camera view)."""
    fig, axes = plt.subplots(len(rendered) + 1, 1, figsize=(14, 1.2 * (len(rendered) + 1) + 0.6), dpi=110)
    axes = np.atleast_1d(axes)
    shown = np.where(range_image > 0, np.clip(range_image / 50.0, 0, 1), 1.0)
    axes[0].imshow(shown, cmap="viridis_r", aspect="auto", interpolation="nearest")
    axes[0].set_title(f"frame {frame}: range (yellow near, purple far or no return)", fontsize=9)
    for ax, (name, semantic) in zip(axes[1:], rendered.items()):
        base = np.repeat(0.25 + 0.5 * (range_image > 0)[..., None], 3, axis=2).astype(np.float32)
        colour = _colourise(semantic)
        labelled = (semantic != labels.BACKGROUND)[..., None]
        ax.imshow(np.where(labelled, colour, base), aspect="auto", interpolation="nearest")
        ax.set_title(name, fontsize=9)
    for ax in axes:
        ax.set_xticks([])
        ax.set_yticks([])
    fig.tight_layout()
    return fig
