"""Figures of an evaluation, written to files (matplotlib, Agg backend, never shown)."""

from __future__ import annotations

import os

import numpy as np

__all__ = ["plot_accuracy_vs_severity", "plot_accuracy_vs_speed", "plot_confusion"]


def _pyplot():
    from damperwatch.figures import pyplot

    return pyplot()


def _save(fig, path: str | os.PathLike) -> None:
    from damperwatch.figures import save_png

    save_png(fig, path)


def _bounds(result: dict) -> dict[str, float]:
    """The targets' bounds by metric key, as the evaluation recorded them."""
    targets = result.get("targets")
    if targets is None:  # evaluate() keeps them per detector; all share the bounds
        targets = next(iter(result.get("detectors", {}).values()), {}).get("targets", {})
    return {key: t["bound"] for key, t in targets.items()}


def plot_confusion(result: dict, path: str | os.PathLike) -> None:
    """Confusion matrices (rows true, columns predicted, row-normalised), one per detector.

    Parameters
    ----------
    result : dict
        Output of :func:`damperwatch.detectors.evaluation.evaluate`.
    path : path-like
        PNG file to write.
    """
    plt = _pyplot()
    names = list(result["detectors"])
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 4.0), squeeze=False)
    for ax, name in zip(axes[0], names):
        conf = result["detectors"][name]["confusion"]
        counts = np.asarray(conf["matrix"], dtype=float)
        share = counts / np.maximum(counts.sum(axis=1, keepdims=True), 1)
        ax.imshow(share, vmin=0, vmax=1, cmap="Blues")
        labels = conf["labels"]
        ax.set_xticks(range(len(labels)), labels)
        ax.set_yticks(range(len(labels)), labels)
        ax.set_xlabel("predicted")
        ax.set_ylabel("true")
        ax.set_title(name)
        for i in range(len(labels)):
            for j in range(len(labels)):
                if counts[i, j]:
                    ax.text(j, i, f"{int(counts[i, j])}", ha="center", va="center",
                            color="white" if share[i, j] > 0.5 else "black", fontsize=8)
    fig.suptitle("confusion (counts; colour = share of the true class)")
    _save(fig, path)


def _curve(ax, table: dict, label: str, marker: str) -> None:
    keys = [k for k, v in table.items() if v["value"] is not None]
    x = [float(k) for k in keys]
    y = [100 * table[k]["value"] for k in keys]
    ax.plot(x, y, marker=marker, label=label)


def _counts(tables: list[dict]) -> str:
    """``"n = lo-hi records per point"`` over the points of some rate tables."""
    n = [v["n"] for t in tables for v in t.values()
         if v.get("value") is not None and v.get("n") is not None]
    if not n:
        return ""
    lo, hi = min(n), max(n)
    return f"n = {lo} records per point" if lo == hi else f"n = {lo}-{hi} records per point"


def plot_accuracy_vs_severity(result: dict, path: str | os.PathLike) -> None:
    """Right-damper rate [%] against the remaining damping fraction, with the targets.

    Parameters
    ----------
    result : dict
        Result of :func:`~damperwatch.detectors.evaluation.evaluate` (JSON-compatible,
        one entry per detector under ``"detectors"``).
    path : str or os.PathLike
        PNG file to write.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, marker in zip(result["detectors"], "osd^v"):
        _curve(ax, result["detectors"][name]["isolation_by_level"], name, marker)
    bounds = _bounds(result)
    levels = [lv for lv in (0.0, 0.2, 0.4, 0.6, 0.8)
              if (f"isolation_{lv:g}" if lv > 0.4 else "isolation_le_0.4") in bounds]
    if levels:
        ax.plot(levels, [100 * bounds[f"isolation_{lv:g}" if lv > 0.4 else "isolation_le_0.4"]
                         for lv in levels], color="grey", linestyle="--", marker="x",
                label="target (minimum)")
    ax.set_xlabel("remaining damping of the failed damper [fraction of c_b]")
    ax.set_ylabel("right damper [%]")
    ax.set_ylim(0, 102)
    ax.set_title(_counts([m["isolation_by_level"] for m in result["detectors"].values()]),
                 fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend()
    _save(fig, path)


def plot_accuracy_vs_speed(result: dict, path: str | os.PathLike) -> None:
    """Right-damper rate and false-alarm rate [%] against the speed [km/h].

    Parameters
    ----------
    result : dict
        Result of :func:`~damperwatch.detectors.evaluation.evaluate` (JSON-compatible,
        one entry per detector under ``"detectors"``).
    path : str or os.PathLike
        PNG file to write.
    """
    plt = _pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for name, marker in zip(result["detectors"], "osd^v"):
        metrics = result["detectors"][name]
        _curve(ax1, metrics["isolation_by_speed"], name, marker)
        _curve(ax2, metrics["false_alarm_by_speed"], name, marker)
    ax1.set_ylabel("right damper, failed records [%]")
    ax1.set_ylim(0, 102)
    ax2.set_ylabel("false alarms, healthy records [%]")
    if "false_alarm_rate" in _bounds(result):
        ax2.axhline(100 * _bounds(result)["false_alarm_rate"], color="grey", linestyle="--",
                    label="target")
    ax1.set_title(_counts([m["isolation_by_speed"] for m in result["detectors"].values()]),
                  fontsize=9)
    ax2.set_title(_counts([m["false_alarm_by_speed"] for m in result["detectors"].values()]),
                  fontsize=9)
    for ax in (ax1, ax2):
        ax.set_xlabel("speed [km/h]")
        ax.grid(alpha=0.3)
        ax.legend()
    _save(fig, path)
