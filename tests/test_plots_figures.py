"""The figures of the plots, compare and animate: thinned paths, colours by σ, shared x, GIF frames."""

import io

import numpy as np
import pytest
from PIL import Image

from agents.engines.reference import run_reference
from agents.results import colors
from agents.results.folder import write_results
from agents.results.plots import plot_errors, plot_trajectories
from agents.view.animate import animate
from agents.view.compare import plot_compare
from scenarios import validate
from swarm_util import random_positions


def _scenario(n, dim, *, sigmas=None, steps=30, graph="cycle"):
    raw = {"name": f"plots-n{n}", "dim": dim, "target": {"position": [0.0] * dim},
           "sensors": {"positions": random_positions(n, dim, seed=n).tolist()},
           "control": {"steps": steps, "step": 0.02}, "network": {"graph": graph}}
    if sigmas is not None:
        raw["sensors"]["sigmas"] = list(sigmas)
    return validate(raw)


def _collection(ax, label):
    found = [c for c in ax.collections if c.get_label() == label or c.get_label().startswith(label)]
    assert len(found) == 1, [c.get_label() for c in ax.collections]
    return found[0]


def _colorbars(fig):
    return [a for a in fig.axes if a is not fig.axes[0] and a.get_ylabel()]


@pytest.mark.parametrize("dim", [2, 3])
def test_many_sensors_draw_fewer_paths_but_every_final_position(dim, tmp_path):
    n = 3 * colors.MAX_PATHS + 7
    result = run_reference(_scenario(n, dim))
    fig = plot_trajectories(result, tmp_path / "t.png")
    ax = fig.axes[0]
    paths = _collection(ax, "paths")
    assert 0 < len(paths.get_segments()) <= colors.MAX_PATHS < n
    assert len(_collection(ax, "end").get_offsets()) == n
    assert len(_collection(ax, "start").get_offsets()) == n
    assert not [line for line in ax.get_lines() if line.get_label().startswith("sensor ")]


def test_a_few_sensors_keep_one_line_each_and_no_colour_bar(tmp_path):
    result = run_reference(_scenario(5, 2))
    fig = plot_trajectories(result, tmp_path / "t.png")
    labels = [line.get_label() for line in fig.axes[0].get_lines()]
    assert [f"sensor {i}" for i in range(5)] == [x for x in labels if x.startswith("sensor ")]
    assert _colorbars(fig) == []


def test_sensors_coloured_by_sigma_with_a_colour_bar(tmp_path):
    sigmas = np.linspace(0.5, 2.0, 6)
    result = run_reference(_scenario(6, 3, sigmas=sigmas))
    fig = plot_trajectories(result, tmp_path / "t.png")
    (bar,) = _colorbars(fig)
    assert bar.get_ylabel().startswith("σ")
    lo, hi = sorted(bar.get_ylim())
    assert lo == pytest.approx(sigmas.min()) and hi == pytest.approx(sigmas.max())
    ends = _collection(fig.axes[0], "end").get_facecolors()
    assert len({tuple(np.round(c, 6)) for c in ends}) == 6  # six σ, six colours


def test_many_sensors_of_one_sigma_get_distinct_colours():
    rgba = colors.SensorColors(40, [1.0] * 40).rgba
    assert len({tuple(c) for c in rgba}) == 40
    assert colors.SensorColors(40, 1.0).mappable is not None


def test_path_steps_thin_and_keep_the_last():
    rows = colors.path_steps(1001, limit=100)
    assert rows[0] == 0 and rows[-1] == 1000 and len(rows) <= 102
    assert list(colors.path_steps(5, limit=100)) == [0, 1, 2, 3, 4]


def test_error_panels_share_x(tmp_path):
    result = run_reference(_scenario(4, 2, steps=20))
    fig = plot_errors(result, tmp_path / "e.png", consensus=np.geomspace(1.0, 1e-3, 21))
    top, bottom = fig.axes
    assert top.get_shared_x_axes().joined(top, bottom)


def test_compare_panels_share_x(tmp_path):
    def series(steps):
        k = np.arange(steps + 1)
        return {"step": k, "optimality_error": 0.5 ** k, "consensus_error": 0.7 ** k}

    rows = [{"run": f"r{i}", "engine": "reference", "graph": "cycle", "estimator": "dac", "m": 1,
             "status": "completed", "scenario": "s", "lower_bound": 1.0} for i in range(2)]
    fig = plot_compare([series(10), series(60)], rows, tmp_path / "c.png")
    top, bottom = fig.axes
    assert top.get_shared_x_axes().joined(top, bottom)
    assert top.get_xlim() == bottom.get_xlim() and top.get_xlim()[1] >= 60


class _Terminal(io.StringIO):
    def isatty(self):
        return True


@pytest.mark.slow
def test_animate_writes_every_frame_and_a_progress_line_on_a_terminal(tmp_path):
    write_results(run_reference(_scenario(12, 3, steps=40, graph="grid")), tmp_path / "run", plots=False)
    quiet, tty = io.StringIO(), _Terminal()
    path, count = animate(tmp_path / "run", tmp_path / "a.gif", max_frames=15, progress=quiet)
    assert count == 15 and Image.open(path).n_frames == 15
    assert quiet.getvalue() == ""
    path, count = animate(tmp_path / "run", tmp_path / "b.gif", max_frames=41, progress=tty)
    assert Image.open(path).n_frames == count == 41
    assert "\r" in tty.getvalue() and "41/41 frames" in tty.getvalue()
