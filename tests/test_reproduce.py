"""``damperwatch reproduce``: files, agreement with the closed form, physics of the tables.

The command runs once in quick mode (module fixture); the tests read what it
wrote.  Reference values are recomputed here from the simulator's closed form
or from the paper's definitions (eq. 45, Table 1), never copied from output.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import re

import numpy as np
import pytest

from damperwatch.cli import main
from damperwatch.simulators import CORNERS, POINTS, DamperState, expected_rms

CASES = {"I": "11", "II": "12", "III": "21", "IV": "22"}
MIRROR = {"B": "B", "B11": "B12", "B12": "B11", "B21": "B22", "B22": "B21"}
EXPECTED_FILES = {
    "report.md",
    "figure6_time_histories.png", "figure7_rms_vs_speed.png", "figure8_damping_ratio.png",
    "figure9_single_damper_frame.png", "figure10_single_damper_centre.png", "record_length.png",
    "figure6_max_rms.csv", "figure7_rms_vs_speed.csv", "figure7_time_domain.csv",
    "figure7_critical_points.csv", "figure7_front_rear_swaps.csv",
    "figure7_wheelbase_filter.csv", "figure8_damping_ratio.csv", "table3_damping_ratio.csv",
    "figure9_single_damper_frame.csv", "figure10_single_damper_centre.csv",
    "agreement_closed_form_vs_records.csv", "record_length_spread.csv",
    "open_choices_closed_form.csv", "open_choices_smoothing_length.csv",
}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """Run the quick reproduction once; return (folder, stdout)."""
    folder = tmp_path_factory.mktemp("repro") / "out"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["reproduce", "--quick", "-o", str(folder)])
    assert code == 0
    return folder, out.getvalue()


def read(folder, name: str) -> list[dict]:
    with open(folder / f"{name}.csv", newline="") as handle:
        return list(csv.DictReader(handle))


def num(row: dict, key: str) -> float:
    return float(row[key])


def test_writes_every_file_and_says_where(run):
    folder, stdout = run
    assert {p.name for p in folder.iterdir()} == EXPECTED_FILES
    for png in folder.glob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert png.stat().st_size > 10_000  # a drawn figure, not an empty canvas
    report = (folder / "report.md").read_text()
    embedded = set(re.findall(r"!\[[^]]*\]\(([^)]+)\)", report))
    assert embedded == {p.name for p in folder.glob("*.png")}
    assert str(folder) in stdout and "report.md" in stdout
    for path in folder.glob("*.csv"):
        rows = read(folder, path.stem)
        assert rows, path.name
        for row in rows:
            for col, value in row.items():
                # Only the band-entry rows (k = 0) of the filter table have no 2a_b / lambda.
                assert value != "" or col == "wheelbase_over_wavelength", (path.name, col)
                assert "np." not in value, (path.name, col)


def test_rms_columns_carry_units(run):
    folder, _ = run
    for path in folder.glob("*.csv"):
        header = path.read_text().splitlines()[0].split(",")
        for col in header:
            if "rms" in col or col.startswith("max_"):
                assert col.endswith("_m_s2"), (path.name, col)
            if "speed" in col:
                assert col.endswith("_km_h"), (path.name, col)


def test_speed_sweep_agrees_with_closed_form(run):
    folder, _ = run
    rows = read(folder, "figure7_rms_vs_speed")
    speeds = [num(r, "speed_km_h") for r in rows]
    assert speeds[0] == 20 and speeds[-1] == 160 and np.allclose(np.diff(speeds), 1.0)
    for r in rows:
        ref = expected_rms(num(r, "speed_km_h"))
        for p in POINTS:
            assert num(r, f"{p}_rms_closed_form_m_s2") == pytest.approx(ref[p], rel=1e-10)
        # Equal dampers: the two sides are equal, so the frame does not roll.
        assert num(r, "B11_rms_closed_form_m_s2") == pytest.approx(
            num(r, "B12_rms_closed_form_m_s2"), rel=1e-9)
        assert num(r, "B21_rms_closed_form_m_s2") == pytest.approx(
            num(r, "B22_rms_closed_form_m_s2"), rel=1e-9)
        # front^2 - rear^2 is four times the bounce-pitch cross term (no roll).
        diff = ref["B11"] ** 2 - ref["B21"] ** 2
        assert 4 * num(r, "bounce_pitch_cross_term_m2_s4") == pytest.approx(diff, rel=1e-8,
                                                                              abs=1e-12)
        assert num(r, "bounce_mean_square_m2_s4") == pytest.approx(ref["B"] ** 2, rel=1e-9)


def test_critical_point_and_swap_follow_from_the_rms(run):
    folder, _ = run
    rows = read(folder, "figure7_rms_vs_speed")
    for r in rows:
        values = {p: num(r, f"{p}_rms_closed_form_m_s2") for p in POINTS}
        assert max(values, key=values.get) in r["critical_point"].split("=")
    ranges = read(folder, "figure7_critical_points")
    assert num(ranges[0], "from_speed_km_h") == 20 and num(ranges[-1], "to_speed_km_h") == 160
    swaps = read(folder, "figure7_front_rear_swaps")
    assert len(swaps) == len(ranges) - 1
    for s in swaps:
        v = num(s, "speed_km_h")
        at = expected_rms(v)
        assert at["B11"] == pytest.approx(at["B21"], rel=1e-5)
        below, above = expected_rms(v - 0.5), expected_rms(v + 0.5)
        higher = "front" if above["B11"] > above["B21"] else "rear"
        assert s["higher_above"] == higher
        assert (below["B11"] - below["B21"]) * (above["B11"] - above["B21"]) < 0


def test_records_agree_with_closed_form(run):
    folder, _ = run
    for r in read(folder, "figure7_time_domain"):
        closed = num(r, "rms_closed_form_m_s2")
        assert closed == pytest.approx(expected_rms(num(r, "speed_km_h"))[r["point"]], rel=1e-10)
        # Paper synthesis: every realisation has the closed-form RMS; only finite-length
        # cross terms (well below 1 % over 2 km) separate a record from it.
        assert num(r, "rms_paper_records_mean_m_s2") == pytest.approx(closed, rel=1e-2)
        # Gaussian amplitudes: a few percent from realisation to realisation.
        assert num(r, "rms_gaussian_realisations_mean_m_s2") == pytest.approx(closed, rel=0.15)
    for r in read(folder, "figure6_max_rms"):
        assert num(r, "rms_closed_form_m_s2") == pytest.approx(expected_rms(140.0)[r["point"]],
                                                               rel=1e-10)
        assert num(r, "max_plotted_record_m_s2") > 2 * num(r, "rms_plotted_record_m_s2")


def test_damping_ratio_reduction(run):
    folder, _ = run
    rows = read(folder, "figure8_damping_ratio")
    by_point = {p: [r for r in rows if r["point"] == p] for p in POINTS}
    for p, series in by_point.items():
        fractions = [num(r, "damping_ratio_over_zeta_b") for r in series]
        assert fractions == pytest.approx([1.0, 0.95, 0.90, 0.85, 0.80, 0.75], abs=1e-12)
        closed = [num(r, "rms_closed_form_m_s2") for r in series]
        for f, c in zip(fractions, closed):
            ref = expected_rms(140.0, DamperState(dict.fromkeys(CORNERS, f)))[p]
            assert c == pytest.approx(ref, rel=1e-10)
        assert np.all(np.diff(closed) > 0), p  # less damping, more vibration
        assert np.all(np.diff([num(r, "increase_closed_form_percent") for r in series]) > 0)
    # All four reduced together: still symmetric between the sides.
    for r in rows:
        if r["point"] in ("B11", "B21"):
            twin = next(t for t in rows if t["point"] == MIRROR[r["point"]]
                        and t["damping_ratio"] == r["damping_ratio"])
            for col in ("rms_closed_form_m_s2", "rms_paper_records_mean_m_s2",
                        "rms_gaussian_records_mean_m_s2"):
                assert num(r, col) == pytest.approx(num(twin, col), rel=1e-9)


def test_table3_damping_ratios_from_eq45(run):
    folder, _ = run
    zeta_b = 4 * 9.05e3 / (2 * math.sqrt(4 * 0.616e6 * 2700.0))  # eq. 45 with Table 1
    rows = read(folder, "table3_damping_ratio")
    assert {r["case"] for r in rows} == set(CASES)
    for case in CASES:
        series = [r for r in rows if r["case"] == case]
        assert [num(r, "damper_fraction_of_c_b") for r in series] == [1, 0.8, 0.6, 0.4, 0.2, 0]
        assert [num(r, "damping_ratio_over_zeta_b") for r in series] == pytest.approx(
            [1.0, 0.95, 0.90, 0.85, 0.80, 0.75], abs=1e-12)
        assert num(series[0], "damping_ratio") == pytest.approx(zeta_b, rel=1e-12)


@pytest.mark.parametrize("name, points", [("figure9_single_damper_frame", POINTS[1:]),
                                          ("figure10_single_damper_centre", ("B",))])
def test_single_damper_tables(run, name, points):
    folder, _ = run
    rows = read(folder, name)
    assert {r["point"] for r in rows} == set(points)
    table = {(r["case"], num(r, "damper_fraction_of_c_b"), r["point"]): r for r in rows}
    for (case, level, point), r in table.items():
        assert r["damper"] == CASES[case]
        ref = expected_rms(140.0, DamperState({CASES[case]: level}))[point]
        assert num(r, "rms_closed_form_m_s2") == pytest.approx(ref, rel=1e-10)
        # Mirror symmetry of the bogie: I <-> II and III <-> IV swap the sides.
        mirror_case = {"I": "II", "II": "I", "III": "IV", "IV": "III"}[case]
        twin = table[(mirror_case, level, MIRROR[point])]
        for col in ("rms_closed_form_m_s2", "rms_paper_records_mean_m_s2",
                    "rms_gaussian_records_mean_m_s2", "increase_closed_form_percent"):
            assert num(r, col) == pytest.approx(num(twin, col), rel=1e-9, abs=1e-9)
        if level < 1:
            assert num(r, "increase_closed_form_percent") > 0
    if name.startswith("figure9"):
        # Paper's conclusion: the largest rise is at the failed damper's point.
        for case, corner in CASES.items():
            rises = {p: num(table[(case, 0.0, p)], "increase_closed_form_percent")
                     for p in points}
            assert max(rises, key=rises.get) == f"B{corner}"


def test_open_choices(run):
    folder, _ = run
    rows = read(folder, "open_choices_closed_form")
    for r in rows:
        if r["choice"] == "J_w" and r["damper_state"] == "none":
            # Equal dampers: nothing rolls, so the wheelset roll inertia cannot matter.
            assert abs(num(r, "change_from_default_percent")) < 1e-8
        if r["choice"] == "track_factor" and r["value"] == "1.0":
            from damperwatch.simulators import BogieParameters

            damper = DamperState({"11": 0.0}) if r["damper_state"] == "11" else DamperState()
            ref = expected_rms(140.0, damper, BogieParameters(track_factor=1.0))[r["point"]]
            assert num(r, "rms_closed_form_m_s2") == pytest.approx(ref, rel=1e-10)
    l0 = read(folder, "open_choices_smoothing_length")
    closed = {r["point"]: num(r, "rms_closed_form_m_s2") for r in l0}
    for r in l0:  # the closed form does not depend on the smoothing length
        assert num(r, "rms_closed_form_m_s2") == closed[r["point"]]


def test_track_period_in_agreement_table(run):
    folder, _ = run
    # Equally spaced wavenumbers between 2 pi / 120 and 2 pi / 3 rad/m, 300 of them.
    period = 2 * math.pi / ((2 * math.pi / 3 - 2 * math.pi / 120) / 299)
    for r in read(folder, "agreement_closed_form_vs_records"):
        assert num(r, "track_period_m") == pytest.approx(period, rel=1e-12)
        assert 0 < num(r, "paper_predicted_std_percent") < 1


def test_window_spread_formula_matches_monte_carlo():
    """The predicted spread of a finite-window mean square, against brute force."""
    from damperwatch.experiments.record_length import mean_square_spread

    rng = np.random.default_rng(7)
    P, n, dt, draws = 12, 400, 0.01, 6000
    omega = 2 * np.pi * (1.0 + 0.23 * np.arange(P))  # equally spaced, like the track
    weights = rng.uniform(0.2, 1.0, P)
    t = np.arange(n) * dt
    for gaussian in (False, True):
        if gaussian:
            amp = np.sqrt(weights) * (rng.standard_normal((draws, P))
                                      + 1j * rng.standard_normal((draws, P))) / np.sqrt(2)
        else:
            amp = np.sqrt(weights) * np.exp(1j * rng.uniform(-np.pi, np.pi, (draws, P)))
        y = (amp @ np.exp(1j * np.outer(omega, t))).real  # (draws, n)
        ms = np.mean(y**2, axis=1)
        window, real = mean_square_spread(weights[:, None], omega, n, dt, gaussian)
        assert np.mean(ms) == pytest.approx(weights.sum() / 2, rel=0.03)
        assert np.std(ms) == pytest.approx(math.hypot(window[0], real[0]), rel=0.06)
        assert (real[0] > 0) == gaussian


def test_records_do_not_depend_on_the_number_of_jobs():
    from damperwatch.experiments.ensemble import Condition, run_conditions
    from damperwatch.simulators import TrackSettings

    conds = [Condition("a", 120.0, track=TrackSettings(length=500.0)),
             Condition("b", 120.0, DamperState({"21": 0.3}), track=TrackSettings(length=500.0))]
    one = run_conditions(conds, ("paper", "gaussian"), (4, 5), n_jobs=1)
    two = run_conditions(conds, ("paper", "gaussian"), (4, 5), n_jobs=2)
    assert one.keys() == two.keys()
    for key in one:
        np.testing.assert_array_equal(one[key].rms, two[key].rms)
        np.testing.assert_array_equal(one[key].peak, two[key].peak)


@pytest.mark.parametrize("make_args", [
    lambda tmp: ["-o", str(tmp / "a_file" / "out")],   # parent is a file
    lambda tmp: ["-o", str(tmp / "a_file")],           # the output is a file
    lambda tmp: ["-o", str(tmp / "out"), "--seeds", "1"],
    lambda tmp: ["-o", str(tmp / "out"), "--jobs", "0"],
])
def test_bad_output_or_options_exit_2_with_one_line(tmp_path, capsys, make_args):
    (tmp_path / "a_file").write_text("not a folder")
    assert main(["reproduce", "--quick", *make_args(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err and "error" in err
    assert (tmp_path / "a_file").read_text() == "not a folder"
    assert not (tmp_path / "out").exists()


def test_fast_realisation_rms_is_steady_state_rms():
    """The many-realisation shortcut gives what the simulator's closed form gives per seed."""
    from damperwatch.experiments.ensemble import Condition
    from damperwatch.experiments.record_length import realisation_rms
    from damperwatch.simulators import TrackSettings, steady_state_rms, synthesise

    track = TrackSettings(synthesis="gaussian", cross_level_sigma=0.5e-3)
    damper = DamperState({"12": 0.3})
    fast = realisation_rms(Condition("x", 120.0, damper, track=track), [3, 4])
    for row, seed in zip(fast, (3, 4)):
        ref = steady_state_rms(synthesise(track, seed), 120.0, damper)
        np.testing.assert_allclose(row, [ref[p] for p in POINTS], rtol=1e-12)


def test_many_gaussian_realisations_centre_on_the_closed_form(run):
    folder, _ = run
    for r in read(folder, "agreement_closed_form_vs_records"):
        n = num(r, "n_many_realisations")
        std = num(r, "many_realisations_std_percent")
        # E|a_p|^2 = U_p^2: the ensemble mean square is the closed form; RMS mean within 4 s.e.
        assert abs(num(r, "many_realisations_mean_minus_closed_form_percent")) < 4 * std / n**0.5
        # and the spread is the chi-square prediction sqrt(sum W^2) / (2 sum W) (within 20 %)
        assert std == pytest.approx(num(r, "gaussian_realisations_predicted_std_percent"),
                                    rel=0.2)


def test_front_rear_asymmetry_needs_dissipation():
    """docs/reproduction.md: the fore-aft contrast is a phase effect of the damping."""
    from damperwatch.simulators import BogieParameters

    def contrast(scale: float) -> float:
        p = BogieParameters(c_b=9.05e3 * scale, c_r=60e3 * scale)
        r = expected_rms(140.0, params=p)
        return (r["B11"] ** 2 - r["B21"] ** 2) / (r["B11"] ** 2 + r["B21"] ** 2)

    values = [abs(contrast(s)) for s in (1.0, 0.1, 0.01)]
    assert values[0] > 0.15 and values[2] < 0.01
    assert values[0] > values[1] > values[2]
