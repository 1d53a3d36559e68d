"""Markdown table of one or more ``hard_conditions.py`` JSON outputs.

Usage::

    python analysis/hard_conditions_table.py analysis/output/hard_conditions.json \\
        analysis/output/hard_conditions_mismatch.json
"""

from __future__ import annotations

import json
import math
import sys


def _ci_upper(k: int, n: int) -> float:
    """One-sided 95 % upper bound of a rate seen k times in n (Clopper-Pearson)."""
    from scipy.stats import beta

    return 1.0 if k == n else float(beta.ppf(0.95, k + 1, n - k))


def table(paths: list[str]) -> str:
    head = ("| detector | mismatch | 0.0 | 0.2 | 0.4 | 0.6 | 0.8 | false alarms "
            "(95 % upper) | severity MAE |")
    rows = [head, "| --- " * 9 + "|"]
    for path in paths:
        data = json.load(open(path))
        for name, res in data["results"].items():
            lv = [res["levels"][k]["isolation_accuracy"] if k in res["levels"] else math.nan
                  for k in ("0.0", "0.2", "0.4", "0.6", "0.8")]
            n = res["n_healthy"]
            k = round(res["false_alarm_rate"] * n)
            mae = res["severity_mae"]
            rows.append(f"| {name} | {data.get('mismatch', 0.0):g} | "
                        + " | ".join("-" if math.isnan(x) else f"{100 * x:.1f}" for x in lv)
                        + f" | {100 * res['false_alarm_rate']:.1f} % ({k}/{n}; "
                          f"{100 * _ci_upper(k, n):.1f} %) | "
                        + (f"{mae:.3f}" if mae is not None and not math.isnan(mae) else "-")
                        + " |")
    return "\n".join(rows)


if __name__ == "__main__":
    print(table(sys.argv[1:]))
