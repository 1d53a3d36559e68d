"""The history part of ``damperwatch demo``: a vehicle's runs, a damper slowly losing damping."""

from __future__ import annotations

import contextlib
import datetime as _dt
from pathlib import Path

import numpy as np

__all__ = ["DEMO_FINAL_LEVEL", "DEMO_HEALTHY_RUNS", "DEMO_LOSS_RUNS", "demo_history"]

#: Healthy runs at the start of the demo history (its baseline).
DEMO_HEALTHY_RUNS = 10
#: Runs over which damper 21 then loses damping at a constant rate (2.5 % a run), to 0.75.
DEMO_LOSS_RUNS = 10
#: Damper 21's remaining fraction at the end of the demo history.
DEMO_FINAL_LEVEL = 0.75


def _level(run: int) -> float:
    """Damper 21's remaining fraction of its own damping in demo run ``run``."""
    step = (1.0 - DEMO_FINAL_LEVEL) / DEMO_LOSS_RUNS
    return 1.0 - step * max(0, run - DEMO_HEALTHY_RUNS + 1)


def demo_history(folder: str | Path, seed: int = 0, speeds=(80.0, 120.0, 160.0),
                 overwrite: bool = False, print_=print, shown: str | Path | None = None
                 ) -> dict:
    """Simulate, score into a history and trend one vehicle; write the trend figure.

    Runs of 1 km at ``speeds`` in turn, one a day: ``DEMO_HEALTHY_RUNS`` healthy,
    then damper 21 losing damping steadily to ``DEMO_FINAL_LEVEL`` over
    ``DEMO_LOSS_RUNS`` runs.  Each run is written as a
    CSV file with a ``# start_time:`` line, scored by the Kalman bank as
    ``damperwatch score FILE --history history.sqlite --vehicle-id demo`` does,
    and the history is trended as ``damperwatch trend`` does.

    Parameters
    ----------
    folder : path-like
        Where ``history/`` (the CSV files), ``history.sqlite`` and
        ``trend_demo.png`` go.
    seed : int
        Seed of the vehicle and of its runs.
    speeds : sequence of float
        Speeds the runs cycle through [km/h].
    overwrite : bool
        Replace an earlier demo history and figure.
    print_ : callable
        Where the report lines go.
    shown : path-like, optional
        The folder the files will be found in, if ``folder`` is a staging folder
        published later (file names in the history and the report use it).

    Returns
    -------
    dict
        The vehicle's ``trend --json`` object, plus the paths under "files".
    """
    from damperwatch.atomic import atomic_output, check_writable
    from damperwatch.commands.trend import format_trend
    from damperwatch.datasets.csvio import read_csv, write_csv
    from damperwatch.detectors.kalman import KalmanDetector
    from damperwatch.monitoring.plots import plot_trend
    from damperwatch.monitoring.record import HistoryWriter, history_payload
    from damperwatch.monitoring.simulated import simulated_vehicle, vehicle_run
    from damperwatch.monitoring.store import read_runs
    from damperwatch.monitoring.trend import vehicle_trend
    from damperwatch.records import Record

    folder = Path(folder)
    place = Path(shown) if shown is not None else folder
    db, figure, csv_dir = folder / "history.sqlite", folder / "trend_demo.png", folder / "history"
    check_writable(db, overwrite)
    check_writable(figure, overwrite)
    for suffix in ("", "-wal", "-shm"):  # a fresh history, not appended to an old one
        with contextlib.suppress(FileNotFoundError):
            Path(f"{db}{suffix}").unlink()
    csv_dir.mkdir(exist_ok=True)
    vehicle = simulated_vehicle(seed)
    run_seeds = np.random.SeedSequence([seed, 7]).generate_state(
        DEMO_HEALTHY_RUNS + DEMO_LOSS_RUNS)
    start = _dt.datetime(2026, 1, 1, 6, 0, tzinfo=_dt.timezone.utc)
    detector = KalmanDetector().fit(None)
    flagged = []
    with HistoryWriter(db, "demo", detector) as history:
        for k, run_seed in enumerate(run_seeds):
            loss = k >= DEMO_HEALTHY_RUNS
            speed = float(speeds[k % len(speeds)])
            record = vehicle_run(vehicle, int(run_seed), "21" if loss else None, _level(k),
                                 speeds=(speed, speed))
            path = csv_dir / f"run{k:02d}.csv"
            # The start time and vehicle go into the file's '# key: value' lines.
            record = Record(record.accelerations, record.fs, record.channels, record.speed_kmh,
                            record.analysis_start,
                            {**record.metadata, "vehicle_id": "demo",
                             "start_time": (start + _dt.timedelta(days=k)).isoformat()})
            write_csv(record, path, overwrite=True)
            # Read back and scored as 'damperwatch score FILE --history' does.
            payload = history_payload(detector, path, read_csv(path, speed_kmh=speed))
            payload["file_name"] = str(place / "history" / path.name)
            history.append(payload)
            if loss and payload["verdict"] == "21":
                flagged.append(k)
    runs = read_runs(db)["demo"]
    trend = vehicle_trend("demo", runs, reference_runs=DEMO_HEALTHY_RUNS)
    with atomic_output(figure, overwrite=True) as tmp:
        plot_trend(trend, tmp)
    step = (1.0 - DEMO_FINAL_LEVEL) / DEMO_LOSS_RUNS
    print_(f"history: {DEMO_HEALTHY_RUNS} healthy runs, then damper 21 losing {step:.1%} of "
           f"its damping per run ({DEMO_LOSS_RUNS} runs, to {DEMO_FINAL_LEVEL:.2f}); single-run "
           "verdicts flagged "
           f"damper 21 in {len(flagged)} of those {DEMO_LOSS_RUNS}"
           + (f", first at run {flagged[0]} ({_level(flagged[0]):.2f} of its damping)"
              if flagged else ""))
    print_(format_trend(trend))
    result = trend.to_json()
    alarm = [a for a in result["alarms"] if a["damper"] == "21"]
    if alarm:
        print_(f"  the sequential test raised the alarm at run {alarm[0]['run']}, damper 21 at "
               f"{_level(alarm[0]['run']):.2f} of its damping")
    print_(f"  figure: {place / figure.name}  (same as: damperwatch trend "
           f"{place / db.name} --reference-runs {DEMO_HEALTHY_RUNS} -o {place})")
    result["files"] = {"history": str(place / db.name), "figure": str(place / figure.name),
                       "csv": str(place / csv_dir.name)}
    return result
