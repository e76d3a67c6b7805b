"""``swarm animate RUN_DIR``: a run's trajectory as a GIF (Pillow) or an MP4 (ffmpeg).

Each frame shows the sensors, their paths so far, the communication graph's edges at the
current placement (among the sensors still in the run), the bearings to the target, the
target (moving, with the fusion's estimate, in tracking runs) and a clock. A long run is
decimated to at most ``max_frames`` evenly spaced steps, always with the first and last.
3D runs are drawn on 3D axes with each altitude plane's outline. Frames are drawn by
blitting only the artists that move (:mod:`agents.view.frames`).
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
    from agents.view.frames import GifFrames, Mp4Frames

    suffix = out.suffix.lower()
    if suffix == ".gif":
        return GifFrames(out, fps)
    if suffix == ".mp4":
        from matplotlib import animation

        if not animation.writers.is_available("ffmpeg"):
            raise BadRunDir(f"--out {out}: an MP4 needs ffmpeg, which is not installed; write a .gif instead")
        return Mp4Frames(out, fps)
    raise BadRunDir(f"--out {out}: expected a .gif or .mp4 file name")


def _alive(summary, n, steps):
    """Return which sensors are in the run at each step (from ``faults.departed``)."""
    alive = np.ones((steps + 1, n), dtype=bool)
    for gone in ((summary.get("faults") or {}).get("departed") or []):
        last = gone.get("last_step")
        if isinstance(last, int) and 0 <= gone.get("agent", -1) < n:
            alive[last + 1:, gone["agent"]] = False
    return alive


def animate(run_dir, out=None, *, fps=DEFAULT_FPS, max_frames=MAX_FRAMES, progress=None):
    """Write the animation of the results folder ``run_dir``; return ``(path, frames)``.

    Parameters
    ----------
    run_dir : str or Path
    out : str or Path, optional
        ``.gif`` or ``.mp4`` (default ``RUN_DIR/trajectory.gif``).
    fps : float
    max_frames : int
    progress : file, optional
        A stream (``sys.stderr``) that shows ``k/N frames`` on one updating line, if it is a
        terminal; None shows nothing.

    Raises
    ------
    agents.view.folder.BadRunDir
        Not a results folder, or an output the machine cannot write.
    NothingToDraw
        The run recorded fewer than two placements (none, or only the initial one).
    """
    from pathlib import Path

    from agents.engines.progress import ProgressBar
    from agents.view.frames import blit_frames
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
    bar = None
    if progress is not None:
        bar = ProgressBar(len(frames), enabled=_is_tty(progress), stream=progress, unit="frames")
    try:
        blit_frames(scene, frames, writer, bar)
    finally:
        if bar is not None:
            bar.close()
    return out, len(frames)


def _is_tty(stream):
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # a closed or odd stream
        return False
