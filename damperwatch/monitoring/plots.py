"""The trend figure of one vehicle, written to a PNG file (matplotlib, Agg backend)."""

from __future__ import annotations

import os

import numpy as np

from damperwatch.monitoring.store import parse_time
from damperwatch.monitoring.trend import VehicleTrend

__all__ = ["plot_trend"]

_COLOURS = {"11": "tab:blue", "12": "tab:orange", "21": "tab:green", "22": "tab:red"}


def plot_trend(trend: VehicleTrend, path: str | os.PathLike) -> None:
    """Each damper's evidence (CUSUM) and remaining fraction against time, alarms marked.

    Top: the CUSUM statistic of each damper [nats] with the watch (h/2) and
    alarm (h) thresholds.  Bottom: each run's remaining-fraction estimate
    (dots) and its running mean with a band of two standard errors.  A
    vertical line and a triangle mark each alarm.

    Parameters
    ----------
    trend : VehicleTrend
        From :func:`~damperwatch.monitoring.trend.vehicle_trend`.
    path : path-like
        PNG file to write (the caller makes the write atomic).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    times = [parse_time(r.time) for r in trend.runs]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9.0, 6.4), sharex=True,
                                      constrained_layout=True)
    h = trend.threshold
    for t in trend.dampers:
        colour = _COLOURS.get(t.damper, "k")
        top.plot(times, t.statistic, "-", color=colour, lw=1.4, label=f"damper {t.damper}")
        bottom.plot(times, t.remaining, ".", color=colour, ms=4, alpha=0.6)
        bottom.plot(times, t.remaining_mean, "-", color=colour, lw=1.4,
                    label=f"damper {t.damper}")
        if np.isfinite(t.remaining_se).any():
            bottom.fill_between(times, t.remaining_mean - 2 * t.remaining_se,
                                t.remaining_mean + 2 * t.remaining_se, color=colour, alpha=0.15,
                                lw=0)
        for k in t.alarms:
            for ax in (top, bottom):
                ax.axvline(times[k], color=colour, ls="--", lw=1.0)
            top.plot([times[k]], [t.statistic[k]], "v", color=colour, ms=9)
    if np.isfinite(h):
        top.axhline(h, color="k", lw=1.0, ls="-", label=f"alarm h = {h:.1f}")
        top.axhline(h / 2, color="0.5", lw=1.0, ls=":", label="watch h/2")
    if trend.reference_runs and trend.runs:
        end = times[min(trend.reference_runs, len(times)) - 1]
        top.axvspan(times[0], end, color="0.9", lw=0, zorder=0, label="healthy reference")
        bottom.axvspan(times[0], end, color="0.9", lw=0, zorder=0)
    top.set_ylabel("CUSUM of the loss LLR [nats]")
    top.set_title(f"vehicle {trend.vehicle_id}: {len(trend.runs)} runs, "
                  f"{len(trend.alarms())} alarm(s)")
    top.legend(loc="upper left", fontsize=8, ncol=3)
    bottom.set_ylabel("remaining damping [fraction of c_b]")
    bottom.set_xlabel("run start time (UTC)")
    bottom.legend(loc="lower left", fontsize=8, ncol=4)
    fig.autofmt_xdate()
    fig.savefig(path, format="png", dpi=110)
    plt.close(fig)
