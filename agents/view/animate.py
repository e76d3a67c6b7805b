"""``swarm animate RUN_DIR``: a run's trajectory as a GIF (Pillow) or an MP4 (ffmpeg).

Each frame shows the sensors, their paths so far, the communication graph's edges at the
current placement (among the sensors still in the run), the bearings to the target, the
target (moving, with the fusion's estimate, in tracking runs) and a clock. A long run is
decimated to at most ``max_frames`` evenly spaced steps, always with the first and last.
3D runs are drawn on 3D axes with each altitude plane's outline.
"""

import numpy as np

from agents.view.folder import BadRunDir, load_run

__all__ = ["DEFAULT_FPS", "MAX_FRAMES", "NothingToDraw", "animate", "frame_steps"]

DEFAULT_FPS = 20
#: The most frames an animation gets (12 s at the default rate).
MAX_FRAMES = 240


class NothingToDraw(RuntimeError):
    """A results folder whose run recorded fewer than two placements (nothing moves: no animation)."""


def frame_steps(steps, max_frames=MAX_FRAMES):
    """Return the steps drawn: at most ``max_frames`` of 0..steps, evenly spaced, ends included."""
    if steps < 0 or max_frames < 1:
        raise ValueError("frame_steps: needs steps >= 0 and max_frames >= 1")
    if steps + 1 <= max_frames:
        return np.arange(steps + 1)
    return np.unique(np.round(np.linspace(0, steps, max_frames)).astype(int))


def _writer(out, fps):
    from matplotlib import animation

    suffix = out.suffix.lower()
    if suffix == ".gif":
        return animation.PillowWriter(fps=fps)
    if suffix == ".mp4":
        if not animation.writers.is_available("ffmpeg"):
            raise BadRunDir(f"--out {out}: an MP4 needs ffmpeg, which is not installed; write a .gif instead")
        return animation.FFMpegWriter(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])
    raise BadRunDir(f"--out {out}: expected a .gif or .mp4 file name")


def _alive(summary, n, steps):
    """Return which sensors are in the run at each step (from ``faults.departed``)."""
    alive = np.ones((steps + 1, n), dtype=bool)
    for gone in ((summary.get("faults") or {}).get("departed") or []):
        last = gone.get("last_step")
        if isinstance(last, int) and 0 <= gone.get("agent", -1) < n:
            alive[last + 1:, gone["agent"]] = False
    return alive


def animate(run_dir, out=None, *, fps=DEFAULT_FPS, max_frames=MAX_FRAMES):
    """Write the animation of the results folder ``run_dir``; return ``(path, frames)``.

    Parameters
    ----------
    run_dir : str or Path
    out : str or Path, optional
        ``.gif`` or ``.mp4`` (default ``RUN_DIR/trajectory.gif``).
    fps : float
    max_frames : int

    Raises
    ------
    agents.view.folder.BadRunDir
        Not a results folder, or an output the machine cannot write.
    NothingToDraw
        The run recorded fewer than two placements (none, or only the initial one).
    """
    from pathlib import Path

    from agents.view.scene import Scene

    run = load_run(run_dir)
    out = Path(out) if out is not None else run.path / "trajectory.gif"
    if not fps > 0:
        raise BadRunDir(f"--fps {fps}: expected a positive number of frames per second")
    writer = _writer(out, fps)
    if not out.parent.is_dir():
        raise BadRunDir(f"--out {out}: the folder {out.parent} does not exist")
    traj = run.trajectory()
    positions = np.asarray(traj["positions"], dtype=float)
    if len(positions) == 0 or not np.isfinite(positions[0]).all():
        raise NothingToDraw(f"{run_dir}: the run recorded no placement to animate ({run.status})")
    if len(positions) < 2:
        raise NothingToDraw(f"{run_dir}: the run recorded only its initial placement, one frame: nothing to "
                            f"animate ({run.status}{': ' + run.summary['reason'] if run.summary.get('reason') else ''})")
    steps = len(positions) - 1
    frames = frame_steps(steps, max_frames)
    scene = Scene(run, positions, _alive(run.summary, positions.shape[1], steps))
    scene.fig.canvas.draw()  # lay the figure out once, then keep that layout for every frame
    scene.fig.set_layout_engine("none")
    with writer.saving(scene.fig, str(out), scene.dpi):
        for k in frames:  # one draw per frame (FuncAnimation.save would draw each twice)
            scene.draw(int(k))
            writer.grab_frame()
    return out, len(frames)
