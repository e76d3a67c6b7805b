"""The colours of the sensors in the plots and the animation, and how to thin many paths.

With sensors of different noise (``sensors.sigmas``) each sensor is coloured by its σ on
one colour map, with a colour bar. With one σ for all, up to :data:`CYCLE_MAX_N` sensors
take matplotlib's colour cycle (and a legend entry each); more take a colour map over their
index, with a colour bar, so that no two sensors share a colour of the cycle.
"""

import numpy as np

__all__ = ["CYCLE_MAX_N", "MAX_PATHS", "MAX_PATH_POINTS", "SensorColors", "path_steps", "shown_paths"]

#: With one σ for all, up to this many sensors get the colours C0..C9 of the cycle.
CYCLE_MAX_N = 10
#: Above this many sensors only every k-th sensor's path is drawn (all final positions are).
MAX_PATHS = 30
#: A drawn path has at most about this many points (every j-th step, the last one always).
MAX_PATH_POINTS = 400
#: The colour map of σ (and of the sensor index above CYCLE_MAX_N sensors).
CMAP = "viridis"


class SensorColors:
    """One colour per sensor, and the colour bar's mappable when there is one.

    Parameters
    ----------
    n : int
    sigmas : sequence of float, optional
        The sensors' σ (one number for all, or n numbers); None is one σ for all.

    Attributes
    ----------
    rgba : ndarray, shape (n, 4)
    mappable : matplotlib.cm.ScalarMappable or None
        What a colour bar shows (None: the colours of the cycle, no bar).
    label : str
        The colour bar's label.
    """

    def __init__(self, n, sigmas=None):
        from matplotlib import colormaps
        from matplotlib.cm import ScalarMappable
        from matplotlib.colors import Normalize, to_rgba_array

        sig = np.ravel(np.asarray(1.0 if sigmas is None else sigmas, dtype=float))
        varies = sig.size == n and bool(np.isfinite(sig).all()) and float(np.ptp(sig)) > 0.0
        self.mappable, self.label = None, ""
        if varies:
            values, self.label = sig, "σ_i (m), range noise"
        elif n > CYCLE_MAX_N:
            values, self.label = np.arange(n, dtype=float), "sensor"
        else:
            self.rgba = to_rgba_array([f"C{i % 10}" for i in range(n)])
            return
        self.mappable = ScalarMappable(Normalize(float(values.min()), float(values.max())), colormaps[CMAP])
        self.mappable.set_array(values)
        self.rgba = self.mappable.to_rgba(values)

    def colorbar(self, fig, ax):
        """Draw the colour bar beside ``ax`` (nothing without a mappable); return it or None."""
        if self.mappable is None:
            return None
        return fig.colorbar(self.mappable, ax=ax, shrink=0.7, pad=0.08, label=self.label)


def shown_paths(n, limit=MAX_PATHS):
    """Return the sensors whose paths are drawn: all up to ``limit``, else every k-th (at most ``limit``)."""
    return np.arange(0, n, max(1, -(-n // limit)))


def path_steps(count, limit=MAX_PATH_POINTS):
    """Return the rows drawn of a path of ``count`` rows: every j-th (at most about ``limit``), the last always."""
    rows = np.arange(0, count, max(1, -(-count // limit)))
    return rows if count == 0 or rows[-1] == count - 1 else np.append(rows, count - 1)
