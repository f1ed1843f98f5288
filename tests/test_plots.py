"""--plot on step, waypoints and fly: the report's figures as PNGs that hold what they should."""

from __future__ import annotations

import sys

import numpy as np
import pytest

pytest.importorskip("matplotlib")
from matplotlib.image import imread  # noqa: E402

from quadsim.record.plots import FLOWN  # noqa: E402

W, H = 800, 700  # the step figure, 8 x 7 in at 100 dpi


def _pixels(path) -> np.ndarray:
    image = imread(path)
    return image[..., :3]


def _share_of_colour(image: np.ndarray, colour: str) -> float:
    from matplotlib.colors import to_rgb

    return float(np.mean(np.all(np.abs(image - np.array(to_rgb(colour))) < 0.08, axis=-1)))


def test_step_plot_is_a_figure_with_the_flown_curve(run_cli, tmp_path):
    out = tmp_path / "step.png"
    code, stdout, err = run_cli("step", "--duration", "2", "--plot", out)
    assert code == 0, err
    assert f"plot in {out}" in stdout
    image = _pixels(out)
    assert image.shape[:2] == (H, W)
    assert image.std() > 0.1  # not blank
    assert (image.mean(axis=-1) < 0.5).mean() > 0.005  # axes, ticks and text are drawn
    assert _share_of_colour(image, FLOWN) > 0.002  # the flown response is drawn


def test_waypoint_plot_shows_all_three_axes(run_cli, tmp_path):
    out = tmp_path / "wp.png"
    code, _, err = run_cli("waypoints", "0,0,1", "0.5,0,1", "0.5,0.5,1.3", "--dwell", "1.5", "--plot", out)
    assert code == 0, err
    image = _pixels(out)
    assert image.shape[:2] == (700, 900)
    # Three panels stacked: the flown curve's colour appears in each third of the height.
    for third in np.array_split(image, 3, axis=0):
        assert _share_of_colour(third, FLOWN) > 0.001


def test_fly_plot_draws_the_map_and_the_errors(run_cli, tiny_map, tmp_path):
    out = tmp_path / "fly.png"
    code, stdout, err = run_cli("fly", tiny_map, "--plot", out)
    assert code == 0, err
    image = _pixels(out)
    assert image.shape[:2] == (700, 1300)
    assert "plot              " in stdout
    assert _share_of_colour(image[:, :650], FLOWN) > 0.0005  # the flown path, in the 3D panel


@pytest.mark.parametrize("plot, says", [("fig.jpg", "ending in .png"), ("nowhere/fig.png", "does not exist")])
def test_a_bad_plot_path_is_refused_before_flying(run_cli, tmp_path, plot, says):
    code, stdout, err = run_cli("step", "--plot", tmp_path / plot)
    assert code == 2 and stdout == ""
    assert err.startswith("error: --plot") and says in err and "\n" == err[-1] and err.count("\n") == 1


def test_missing_matplotlib_is_one_line_naming_the_extra(run_cli, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib raises ImportError
    code, stdout, err = run_cli("waypoints", "0,0,1", "0,0,1.2", "--plot", tmp_path / "wp.png")
    assert code == 2 and stdout == ""
    assert err == "error: --plot needs matplotlib, which is not installed: pip install 'quadsim[plot]'\n"
    assert not (tmp_path / "wp.png").exists()
