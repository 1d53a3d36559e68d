"""A corpus of careless and hostile inputs: each is refused in one line on stderr,
with exit status 2, no traceback and no output file (issue 12)."""

from __future__ import annotations

import os
import shutil

import h5py
import pytest

from damperwatch.cli import main

#: name -> (argv with {data}, {nospec}, {trunc}, {out} placeholders, expected text).
CASES = {
    "info_no_spec": (["dataset", "info", "{nospec}"], "damaged or incomplete"),
    "export_no_spec": (["dataset", "export", "{nospec}", "--index", "0", "-o", "{out}"],
                       "damaged or incomplete"),
    "verify_no_spec": (["dataset", "verify", "{nospec}"], "damaged or incomplete"),
    "train_no_spec": (["train", "{nospec}", "-o", "{out}"], "damaged or incomplete"),
    "evaluate_no_spec": (["evaluate", "{nospec}", "-o", "{out}"], "damaged or incomplete"),
    "info_truncated": (["dataset", "info", "{trunc}"], "is truncated"),
    "evaluate_jobs_0": (["evaluate", "{data}", "--jobs", "0", "-o", "{out}"],
                        "--jobs: must be a positive number"),
    "evaluate_seed_negative": (["evaluate", "{data}", "--seed", "-1", "-o", "{out}"],
                               "--seed: must be an integer >= 0"),
    "train_max_healthy_negative": (["train", "{data}", "--detector", "rms", "--max-healthy",
                                    "-1", "-o", "{out}"], "--max-healthy: must be an integer"),
    "simulate_speed_crawl": (["simulate", "--speed", "0.001", "-o", "{out}"],
                             "3.6e+09 samples per channel"),
    "simulate_length_huge": (["simulate", "--length", "1e9", "-o", "{out}"],
                             "samples per channel"),
    "generate_speed_crawl": (["generate", "-o", "{out}", "--speeds", "0.001", "--jobs", "1"],
                             "samples per channel"),
    "simulate_sigma_in_metres": (["simulate", "--sigma", "0.0014", "-o", "{out}"],
                                 "looks like metres: give 1.4"),
    "generate_sigma_in_metres": (["generate", "-o", "{out}", "--sigma", "0.001:0.002"],
                                 "--sigma is in mm"),
    "simulate_cross_level_in_metres": (["simulate", "--cross-level", "0.0005", "-o", "{out}"],
                                       "--cross-level is in mm"),
    "score_device": (["score", "/dev/zero", "--speed", "100"], "not a regular file"),
    "score_classifier_without_model": (["score", "{data}", "--speed", "100", "--detector",
                                        "classifier"], "needs training: pass --model"),
    "evaluate_classifier_without_model": (["evaluate", "{data}", "--detector", "classifier",
                                           "-o", "{out}"], "needs training: pass --model"),
    "train_false_alarm_rate": (["train", "{data}", "--false-alarm-rate", "2", "-o", "{out}"],
                               "rate in (0, 1) or 'none'"),
    "train_unknown_point": (["train", "{data}", "--points", "B21,B33", "-o", "{out}"],
                            "'B33' is not one of"),
    "generate_unknown_channel": (["generate", "-o", "{out}", "--channels", "B11", "X"],
                                 "'X' is not one of"),
    "generate_levels_not_numbers": (["generate", "-o", "{out}", "--levels", "0.4,abc"],
                                    "--levels"),
    "simulate_seed_negative": (["simulate", "--seed", "-3", "-o", "{out}"],
                               "--seed: must be an integer >= 0"),
}


@pytest.fixture
def paths(tiny_dataset, tmp_path):
    nospec = tmp_path / "nospec.h5"
    shutil.copy(tiny_dataset, nospec)
    with h5py.File(nospec, "r+") as f:
        del f.attrs["spec"]
    trunc = tmp_path / "trunc.h5"
    data = tiny_dataset.read_bytes()
    trunc.write_bytes(data[:len(data) // 2])
    return {"data": str(tiny_dataset), "nospec": str(nospec), "trunc": str(trunc),
            "out": str(tmp_path / "output.file")}


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_is_one_line_exit_2_and_no_output(name, paths, capsys):
    argv, expected = CASES[name]
    argv = [a.format(**paths) for a in argv]
    code = main(argv)
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert code == 2
    assert "Traceback" not in captured.err
    # One line naming the problem (score adds its "n of m files" summary line).
    assert 1 <= len(lines) <= 2 and expected in lines[0], captured.err
    assert len(lines[0]) < 400
    assert not os.path.exists(paths["out"])


def test_truncated_file_is_not_called_locked(paths):
    from damperwatch.datasets import open_dataset
    from damperwatch.exceptions import InputDataError

    with pytest.raises(InputDataError, match="truncated") as info:
        open_dataset(paths["trunc"])
    assert "another process" not in str(info.value)


def test_permission_error_is_not_told_to_regenerate(tmp_path, monkeypatch):
    from damperwatch.datasets import schema

    def denied(*args, **kwargs):
        raise PermissionError(13, "Unable to synchronously open file (unable to open file: "
                                  "name = 'x.h5', errno = 13, error message = 'Permission "
                                  "denied', flags = 0, o_flags = 0)")

    monkeypatch.setattr(schema.h5py, "File", denied)
    with pytest.raises(Exception, match="permission denied; check the file's permissions") \
            as info:
        schema.open_h5(tmp_path / "x.h5", "r")
    assert "--overwrite" not in str(info.value)


@pytest.mark.parametrize("call, expected", [
    ("simulate(1e-6)", "samples per channel"),
    ("simulate(140, track=TrackSettings(length=1e9))", "samples per channel"),
    ("simulate(140, track='QN1')", "TrackSettings.for_quality"),
    ("simulate(True)", "speed must be a number"),
    ("simulate(140, [0.4])", "damper must be a DamperState"),
])
def test_python_misuse_is_a_parameter_error(call, expected):
    from damperwatch.exceptions import ParameterError
    from damperwatch.simulators import TrackSettings, simulate  # noqa: F401

    with pytest.raises(ParameterError, match=expected):
        eval(call)


def test_a_dict_is_accepted_as_a_damper_state():
    from damperwatch.simulators import DamperState, simulate

    track = __import__("damperwatch.simulators", fromlist=["TrackSettings"]).TrackSettings(
        length=400.0)
    a = simulate(160.0, {"21": 0.4}, track=track, fs=200.0)
    b = simulate(160.0, DamperState({"21": 0.4}), track=track, fs=200.0)
    assert (a.accelerations == b.accelerations).all()


@pytest.mark.parametrize("argv", [
    ["simulate", "--vehicle", "{vehicle}", "--length", "400", "-o", "{vehicle}", "--overwrite"],
    ["generate", "--vehicle", "{vehicle}", "-o", "{vehicle}", "--overwrite", "--jobs", "1"],
    ["train", "{data}", "--detector", "rms", "--vehicle", "{vehicle}", "-o", "{vehicle}",
     "--overwrite"],
])
def test_no_command_writes_over_a_vehicle_file_it_reads(argv, tiny_dataset, tmp_path, capsys):
    vehicle = tmp_path / "bogie.toml"
    assert main(["vehicle", "--template"]) == 0
    vehicle.write_text(capsys.readouterr().out)
    before = vehicle.read_bytes()
    assert main([a.format(vehicle=vehicle, data=tiny_dataset) for a in argv]) == 2
    assert "is the input" in capsys.readouterr().err
    assert vehicle.read_bytes() == before
