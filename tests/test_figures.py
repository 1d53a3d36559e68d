"""One figure convention: every PNG at the same DPI, palette colours, written atomically."""

import pytest
from PIL import Image

from damperwatch.detectors import plots
from damperwatch.exceptions import DamperwatchError
from damperwatch.experiments import plotting
from damperwatch.figures import DPI, PALETTE_COLOURS, pyplot, save_png

RESULT = {
    "detectors": {"rms": {
        "isolation_by_level": {"0": {"value": 1.0, "n": 20}, "0.4": {"value": 0.9, "n": 20},
                               "0.8": {"value": 0.5, "n": 20}},
        "isolation_by_speed": {"100": {"value": 0.9, "n": 60}},
        "false_alarm_by_speed": {"100": {"value": 0.02, "n": 50}},
        "confusion": {"labels": ["none", "21"], "matrix": [[3, 1], [0, 4]]}}},
    "targets": {"isolation_le_0.4": {"bound": 0.99}, "isolation_0.6": {"bound": 0.95},
                "isolation_0.8": {"bound": 0.8}, "false_alarm_rate": {"bound": 0.01}},
}


def test_evaluation_and_experiment_figures_share_dpi_and_palette(tmp_path):
    plots.plot_accuracy_vs_severity(RESULT, tmp_path / "sev.png")
    fig = pyplot().figure(figsize=(6, 4))
    fig.add_subplot().plot([0, 1], [0, 1])
    plotting.save(fig, tmp_path, "exp")
    for name in ("sev.png", "exp.png"):
        image = Image.open(tmp_path / name)
        assert image.size == (6 * DPI, 4 * DPI)  # both 6 x 4 in at the one DPI
        assert image.mode == "P" and len(image.getcolors(256)) <= PALETTE_COLOURS
    assert plotting.DPI == DPI


def test_a_failed_figure_leaves_no_file(tmp_path):
    fig = pyplot().figure()
    fig.add_subplot().plot([0, 1], [0, 1])
    with pytest.raises(DamperwatchError, match="does not exist"):
        save_png(fig, tmp_path / "missing" / "x.png")
    assert list(tmp_path.iterdir()) == []


def test_target_lines_come_from_the_evaluation_not_the_plot(tmp_path, monkeypatch):
    drawn = []
    original = pyplot().Axes.plot

    def spy(ax, x, y, *args, **kwargs):
        if kwargs.get("label") == "target (minimum)":
            drawn.append((list(x), list(y)))
        return original(ax, x, y, *args, **kwargs)

    monkeypatch.setattr(pyplot().Axes, "plot", spy)
    plots.plot_accuracy_vs_severity(RESULT, tmp_path / "a.png")
    assert drawn == [([0.0, 0.2, 0.4, 0.6, 0.8], [99.0, 99.0, 99.0, 95.0, 80.0])]
    drawn.clear()
    plots.plot_accuracy_vs_severity({**RESULT, "targets": {}}, tmp_path / "b.png")
    assert drawn == []
