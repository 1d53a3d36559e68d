"""Vehicle files: BogieParameters from TOML, the template, --vehicle on the commands."""

import math

import pytest

from damperwatch.cli import main
from damperwatch.datasets.csvio import read_csv
from damperwatch.exceptions import ParameterError
from damperwatch.simulators import BogieParameters, expected_rms
from damperwatch.simulators.parameters import PARAMETER_INFO
from damperwatch.simulators.simulate import lead_in_time
from damperwatch.vehicle import load_vehicle, parse_vehicle, vehicle_template, vehicle_toml

#: A bogie unlike Table 1 in every field that moves the frame response.
OTHER = {"m_b": 3100.0, "J_btheta": 1900.0, "J_bphi": 1500.0, "k_b": 1.2e6, "c_b": 15e3, "a_b": 1.4,
         "track_factor": 1.0}


def test_from_dict_inverts_to_dict():
    p = BogieParameters(**OTHER)
    assert BogieParameters.from_dict(p.to_dict()) == p
    assert BogieParameters.from_dict({}) == BogieParameters()
    # integers are numbers too; they come back as floats
    assert BogieParameters.from_dict({"m_b": 3100}).m_b == 3100.0


@pytest.mark.parametrize("values, key", [
    ({"mb": 3100.0}, "'mb'"),
    ({"m_b": "3100"}, "m_b"),
    ({"k_b": True}, "k_b"),
    ({"m_w": [1400.0]}, "m_w"),
    ({"m_b": -2700.0}, "m_b"),
    ({"J_btheta": 0.0}, "J_btheta"),
    ({"c_b": float("nan")}, "c_b"),
])
def test_from_dict_names_the_bad_key(values, key):
    with pytest.raises(ParameterError, match=key):
        BogieParameters.from_dict(values)


def test_keys_left_out_keep_table_1(tmp_path):
    path = tmp_path / "bogie.toml"
    path.write_text("# my bogie\nm_b = 3100.0  # kg\nk_b = 700000\n")
    p = load_vehicle(path)
    assert (p.m_b, p.k_b) == (3100.0, 7e5)
    assert p.with_changes(m_b=2700.0, k_b=0.616e6) == BogieParameters()


def test_template_lists_every_key_and_reads_back_as_table_1():
    text = vehicle_template()
    keys = [line.split("=")[0].strip() for line in text.splitlines()
            if line and not line.startswith("#")]
    assert keys == list(BogieParameters().to_dict())
    for name, (unit, _, source) in PARAMETER_INFO.items():
        line = next(ln for ln in text.splitlines() if ln.startswith(f"{name} ="))
        assert f"[{unit}]" in line and source in line
    assert parse_vehicle(text) == BogieParameters()
    p = BogieParameters(**OTHER)
    assert parse_vehicle(vehicle_toml(p)) == p


@pytest.mark.parametrize("text, words", [
    ("m_b = 3100.0\nwheelbase = 2.5\n", ["'wheelbase'", "bogie.toml"]),
    ("m_b = 'heavy'\n", ["m_b", "number"]),
    ("m_b = -3100.0\n", ["m_b", "> 0"]),
    ("m_b: 3100\n", ["not valid TOML", "line 1"]),
    ("[bogie]\nm_b = 3100.0\n", ["[bogie]", "top-level"]),
])
def test_bad_vehicle_file_is_one_line_and_exit_2(tmp_path, capsys, text, words):
    path = tmp_path / "bogie.toml"
    path.write_text(text)
    with pytest.raises(ParameterError):
        load_vehicle(path)
    assert main(["modes", "--vehicle", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    for word in words:
        assert word in err


def test_missing_vehicle_file(tmp_path, capsys):
    assert main(["simulate", "--vehicle", str(tmp_path / "none.toml")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_vehicle_template_command(capsys):
    assert main(["vehicle", "--template"]) == 0
    assert parse_vehicle(capsys.readouterr().out) == BogieParameters()


def test_simulate_with_a_vehicle_file_matches_expected_rms(tmp_path, capsys):
    """The file's bogie reaches the simulator: the record's RMS is the closed form's for
    those parameters, not Table 1's (the paper's synthesis: every seed's RMS is the
    ensemble RMS, to the 1 % of a 2 km record's finite-time cross terms)."""
    path = tmp_path / "bogie.toml"
    path.write_text("".join(f"{k} = {v!r}\n" for k, v in OTHER.items()))
    out = tmp_path / "run.csv"
    assert main(["simulate", "--vehicle", str(path), "--speed", "140", "--seed", "3",
                 "-o", str(out)]) == 0
    params = BogieParameters(**OTHER)
    record = read_csv(out, analysis_start=lead_in_time(140.0, params))
    own, table1 = expected_rms(140.0, params=params), expected_rms(140.0)
    for point, value in record.rms().items():
        assert value == pytest.approx(own[point], rel=0.01)
    # ... and Table 1's differs by far more than that tolerance
    assert max(abs(own[p] / table1[p] - 1) for p in own) > 0.05


def test_modes_with_a_vehicle_file(tmp_path, capsys):
    """The frame bounce on rigid wheelsets is sqrt(4 k_b / m_b): the file moves it."""
    path = tmp_path / "bogie.toml"
    path.write_text("m_b = 5400.0\n")
    assert main(["modes"]) == 0
    base = capsys.readouterr().out
    assert main(["modes", "--vehicle", str(path)]) == 0
    heavy = capsys.readouterr().out
    assert base != heavy
    from damperwatch.simulators.modes import modes

    def bounce(params):
        return next(m.natural_frequency for m in modes(params) if m.label == "frame bounce")

    assert bounce(BogieParameters(m_b=5400.0)) / bounce(None) == pytest.approx(
        1 / math.sqrt(2), rel=0.02)


def test_a_model_file_keeps_its_vehicle(tmp_path, capsys):
    from damperwatch.detectors.persistence import load_detector, save_detector
    from damperwatch.detectors.rms import RMSDetector

    params = BogieParameters(**OTHER)
    model = tmp_path / "m.skops"
    save_detector(RMSDetector(params=params).fit(None), model)
    assert load_detector(model).params == params
    # scoring with that model under another vehicle is refused, before any file is read
    path = tmp_path / "table1.toml"
    path.write_text("m_b = 2700.0\n")
    assert main(["score", str(tmp_path / "x.csv"), "--speed", "140", "--model", str(model),
                 "--vehicle", str(path)]) == 2
    assert "keeps its vehicle" in capsys.readouterr().err
