"""The angles at the target in the results: a list for a few sensors, statistics always.

``summary.json`` lists the ``n (n - 1) / 2`` angles (``final.angles_deg``) up to
:data:`LISTED_MAX_N` sensors and gives ``final.angle_stats`` (pairs, min, max, mean)
for any n; ``trajectory.npz`` holds the full lists (``angles_deg``,
``baseline_angles_deg``) up to :data:`NPZ_MAX_N` sensors. (At 2,000 sensors the two
lists made summary.json 106 MB.)
"""

import numpy as np

from consensus.problem.angles import angle_stats
from consensus.problem.placement import PlacementError, pairwise_angles

__all__ = ["LISTED_MAX_N", "NPZ_MAX_N", "angle_fields", "full_angles"]

#: Up to this many sensors summary.json lists every angle (45 pairs).
LISTED_MAX_N = 10
#: Up to this many sensors trajectory.npz holds every angle (about 500,000 pairs, 4 MB).
NPZ_MAX_N = 1000


def angle_fields(s, p):
    """Return ``{"angles_deg": list or None, "angle_stats": dict or None}`` of a placement."""
    s = np.asarray(s, dtype=float)
    if not np.isfinite(s).all():
        return {"angles_deg": None, "angle_stats": None}
    try:
        stats = angle_stats(s, p)
        listed = pairwise_angles(s, p) if len(s) <= LISTED_MAX_N else None
    except PlacementError:
        return {"angles_deg": None, "angle_stats": None}
    return {"angles_deg": listed, "angle_stats": stats}


def full_angles(s, p):
    """Return every angle of a placement (for trajectory.npz), or None when too many or undefined."""
    s = np.asarray(s, dtype=float)
    if len(s) > NPZ_MAX_N or not np.isfinite(s).all():
        return None
    try:
        return pairwise_angles(s, p)
    except PlacementError:
        return None
