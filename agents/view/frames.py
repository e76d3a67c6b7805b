"""The frames of ``swarm animate``: drawn by blitting, written as a GIF (Pillow) or an MP4 (ffmpeg).

The figure is drawn once without its animated artists; each frame restores that
background, draws only the artists that move and hands the canvas' pixels to the writer.
A GIF's frames are quantized by Pillow to one palette (a fast octree of the last frame,
which holds every path; no dithering) and written at the end;
an MP4's are piped raw to ffmpeg as they are drawn.
"""

import numpy as np

__all__ = ["GifFrames", "Mp4Frames", "blit_frames"]


class GifFrames:
    """Collect RGBA frames and write them as a looping GIF with Pillow.

    Parameters
    ----------
    out : Path
    fps : float
    """

    def __init__(self, out, fps):
        self.out, self.fps, self.frames, self.palette = out, fps, [], None

    def open(self, fig):
        """Nothing to start for a GIF."""

    def sample(self, rgba):
        """Take the palette of every frame from this one (an ``(h, w, 4)`` uint8 array)."""
        from PIL import Image

        self.palette = _rgb(rgba).quantize(colors=255, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)

    def add(self, rgba):
        """Quantize one frame (an ``(h, w, 4)`` uint8 array) to the palette and keep it."""
        from PIL import Image

        if self.palette is None:
            self.sample(rgba)
        self.frames.append(_rgb(rgba).quantize(palette=self.palette, dither=Image.Dither.NONE))

    def close(self):
        """Write the GIF (every frame ``1000 / fps`` ms, looping)."""
        first, *rest = self.frames
        first.save(self.out, save_all=True, append_images=rest, duration=int(round(1000 / self.fps)),
                   loop=0, disposal=1)


class Mp4Frames:
    """Pipe RGBA frames to ffmpeg (H.264, yuv420p) through matplotlib's FFMpegWriter.

    Parameters
    ----------
    out : Path
    fps : float
    """

    def __init__(self, out, fps):
        from matplotlib import animation

        self.out = out
        self.writer = animation.FFMpegWriter(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])

    def sample(self, rgba):
        """Nothing to learn from a frame for an MP4."""

    def open(self, fig):
        """Start ffmpeg for the size of ``fig`` (which it may round to even pixels)."""
        self.writer.setup(fig, str(self.out), fig.dpi)

    def add(self, rgba):
        """Send one frame to ffmpeg."""
        self.writer._proc.stdin.write(np.ascontiguousarray(rgba).tobytes())  # noqa: SLF001 - its pipe

    def close(self):
        """Wait for ffmpeg to finish the file."""
        self.writer.finish()


def _rgb(rgba):
    from PIL import Image

    return Image.fromarray(np.ascontiguousarray(rgba[..., :3]), "RGB")


def blit_frames(scene, steps, sink, progress=None):
    """Draw ``scene`` at each of ``steps`` and hand each frame to ``sink``.

    Parameters
    ----------
    scene : agents.view.scene.Scene
        Its ``moving`` artists are animated (left out of a full draw).
    steps : sequence of int
    sink : GifFrames or Mp4Frames
    progress : agents.engines.progress.ProgressBar, optional
        Updated after each frame.
    """
    fig, canvas = scene.fig, scene.fig.canvas
    sink.open(fig)
    canvas.draw()  # lay the figure out once, then keep that layout for every frame
    fig.set_layout_engine("none")
    canvas.draw()  # the background: everything but the animated artists
    background = canvas.copy_from_bbox(fig.bbox)
    sink.sample(_blit(scene, steps[-1], background))
    for count, k in enumerate(steps, start=1):
        sink.add(_blit(scene, k, background))
        if progress is not None:
            progress.update(count)
    if progress is not None:
        progress.phase(f"writing {sink.out.name} ({len(steps)} frames)")
    sink.close()


def _blit(scene, k, background):
    """Return the pixels of ``scene`` at step ``k``: ``background`` with the moving artists over it."""
    canvas = scene.fig.canvas
    canvas.restore_region(background)
    renderer = canvas.get_renderer()
    for artist in scene.draw(int(k)):
        if hasattr(artist, "do_3d_projection"):
            artist.do_3d_projection()
        artist.draw(renderer)
    return np.asarray(canvas.buffer_rgba())
