"""Shared figure conventions: Agg backend, one colour per point, atomic PNG files.

Figures are always written to files, never shown.
"""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")  # before pyplot: no display is ever needed

import matplotlib.pyplot as plt
import numpy as np

from damperwatch.figures import DPI, PALETTE_COLOURS, save_png
from damperwatch.simulators.dofs import POINT_TABLE

__all__ = [
    "DPI",
    "PALETTE_COLOURS",
    "POINT_COLOURS",
    "POINT_STYLES",
    "SYNTHESIS_MARKERS",
    "new_figure",
    "plot_records",
    "save",
]


#: Colour by position on the frame (longitudinal, lateral sign): the centre black,
#: the leading end blues, the trailing end reds.
_COLOUR_AT = {(0, 0): "black", (1, -1): "tab:blue", (1, 1): "tab:cyan",
              (-1, -1): "tab:red", (-1, 1): "tab:orange"}
#: One colour per reference point, the same in every figure.
POINT_COLOURS = {p.name: _COLOUR_AT[(p.longitudinal, p.lateral)] for p in POINT_TABLE}
#: Line styles: side-2 points dashed, so that equal curves stay visible.
POINT_STYLES = {p.name: "--" if p.lateral > 0 else "-" for p in POINT_TABLE}
#: Markers of the time-domain means per synthesis.
SYNTHESIS_MARKERS = {"paper": "o", "gaussian": "s"}


def new_figure(nrows: int = 1, ncols: int = 1, size: tuple[float, float] = (8.0, 5.0),
               **kwargs):
    """A figure and its axes (``plt.subplots``) with a light grid on every axis.

    Parameters
    ----------
    nrows, ncols : int
        Number of rows and columns of axes.
    size : (float, float)
        Figure width and height [inch].
    **kwargs
        Passed on to ``plt.subplots``.
    """
    fig, axes = plt.subplots(nrows, ncols, figsize=size, squeeze=False, **kwargs)
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    return fig, axes


def plot_records(ax, x: np.ndarray, stats: dict, point: int, colour: str,
                 offset: float = 0.0, label: bool = True, scale: float = 1.0) -> None:
    """Mean +/- one standard deviation over seeds, one marker style per synthesis.

    Parameters
    ----------
    ax : matplotlib Axes
    x : ndarray, shape (n,)
        Abscissae of the conditions.
    stats : dict of str to list of SeedStatistics
        Per synthesis, one entry per abscissa.
    point : int
        Index into ``POINTS``.
    colour : str
    offset : float
        Horizontal shift of the markers so that the syntheses do not hide each other.
    label : bool
        Put the synthesis into the legend.
    scale : float
        Multiplier of the plotted values.
    """
    for i, (name, series) in enumerate(stats.items()):
        rms = np.array([s.rms[:, point] for s in series]) * scale
        ax.errorbar(np.asarray(x) + (i - 0.5) * offset, rms.mean(axis=1),
                    yerr=rms.std(axis=1, ddof=1), fmt=SYNTHESIS_MARKERS.get(name, "^"),
                    color=colour, mfc="none" if name == "paper" else colour, ms=4,
                    capsize=2, lw=0.8, label=f"{name} records, mean ± std" if label else None)


def save(fig, folder: str | os.PathLike, name: str) -> str:
    """Write ``fig`` as ``<folder>/<name>.png`` atomically, close it, return the path.

    :func:`damperwatch.figures.save_png`: the one convention of every figure.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure to write; closed afterwards.
    folder : str or os.PathLike
        Existing folder to write into.
    name : str
        File name without the ``.png`` suffix.
    """
    return save_png(fig, os.path.join(folder, f"{name}.png"))
