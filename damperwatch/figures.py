"""The one figure convention: Agg backend, one resolution, palette PNGs, atomic files.

Every figure damperwatch writes (the paper's experiments, the evaluation, the
command line's) goes through :func:`save_png`, so they share a resolution and
are written whole or not at all.  Figures are always written to files, never
shown.
"""

from __future__ import annotations

import io
import os

__all__ = ["DPI", "PALETTE_COLOURS", "pyplot", "save_png"]

#: Resolution of the written PNG files [dots per inch]; small files, readable text.
DPI = 90
#: Colours of the written PNG palette.
PALETTE_COLOURS = 128


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (no display is ever needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_png(fig, path: str | os.PathLike, tight: bool = True) -> str:
    """Write ``fig`` to ``path`` as PNG atomically, close it, return the path.

    The image is reduced to a palette of :data:`PALETTE_COLOURS` colours
    (Pillow, which matplotlib depends on): a third of the size, no visible
    change for line plots.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure to write; closed afterwards.
    path : path-like
        The PNG file.
    tight : bool
        Apply ``tight_layout`` first.
    """
    from PIL import Image

    from damperwatch.atomic import atomic_output

    if tight:
        fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=DPI)
    pyplot().close(fig)
    buffer.seek(0)
    image = Image.open(buffer).convert("RGB").quantize(
        colors=PALETTE_COLOURS, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    with atomic_output(path) as tmp:
        image.save(tmp, format="PNG", optimize=True)
    return str(path)
