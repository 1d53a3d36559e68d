"""Monitoring history: each vehicle's scored runs in a database, and a sequential decision.

``store``: the SQLite history (one row per scored file); ``evidence``: the per-run,
per-damper evidence a detector gives; ``sequential``: the per-damper CUSUM with
states ok / watch / alarm and the remaining fraction over time; ``record``: the one
call ``damperwatch score --history`` makes after each file.  See ``docs/monitoring.md``.
"""

from damperwatch.monitoring.store import (
    SCHEMA_VERSION,
    HistoryError,
    RunRow,
    append_run,
    open_history,
    read_runs,
)

__all__ = ["SCHEMA_VERSION", "HistoryError", "RunRow", "append_run", "open_history",
           "read_runs"]
