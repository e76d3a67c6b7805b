"""The ``[sensors]`` table: written positions, or a generated swarm drawn from the seed.

Written: ``positions`` (n rows of d numbers), ``sigmas`` (n numbers or one for all),
``altitudes`` (with the altitude constraint). Generated, instead of ``positions``:

```toml
[sensors]
n = 1000
box = [[-10.0, 10.0], [-10.0, 10.0], [0.0, 5.0]]   # one [lo, hi] per axis, lo < hi
sigmas = 1.0                                        # one number for all, or n numbers
# on_constraint = true                              # ellipse constraint: on the ellipse, no box
```

The positions come from their own stream,
``default_rng(SeedSequence(seed, spawn_key=(PLACEMENT_STREAM,)))``, so they do not
depend on (or disturb) the sensors' noise streams (``spawn_key=(i,)``, ``i < n``). Row
``i`` is the draws ``i d .. i d + d - 1`` of ``random((n, d))`` scaled to the box, or
with ``on_constraint`` the angle ``2 pi u_i`` on the ellipse. A drawn sensor nearer to
the target than :data:`NEAR` times the size of the box (or of the ellipse) is drawn
again, in order, from the same stream, so the result is still fixed by the seed.

The resolved scenario holds the drawn positions (and altitudes), not ``n``/``box``:
the scenario.toml of a run then gives the same trajectory on any numpy version
(numpy does not promise that a seeded stream stays the same across releases) and every
engine reads the positions as it reads written ones.
"""

import math

import numpy as np

from consensus.problem.placement import MIN_RANGE
from scenarios.fields import ScenarioError, read_bool, read_float, read_int, read_matrix, read_vector

__all__ = ["GENERATOR_KEYS", "MAX_GENERATED", "NEAR", "PLACEMENT_STREAM", "SENSOR_KEYS", "draw_positions",
           "read_generated", "read_sensors"]

#: Spawn key of the placement stream: larger than any sensor index, so never a noise stream.
PLACEMENT_STREAM = 2 ** 32
#: The most sensors ``sensors.n`` may ask for.
MAX_GENERATED = 1_000_000
#: A drawn sensor nearer to the target than NEAR x (box diagonal or ellipse's a + b) is redrawn.
NEAR = 1e-6
#: Keys of ``[sensors]`` that only a generated swarm reads.
GENERATOR_KEYS = ("n", "box", "on_constraint")
SENSOR_KEYS = ("positions", "sigmas", "altitudes") + GENERATOR_KEYS
_MAX_REDRAWS = 100


def read_sensors(t, sc):
    """Return the resolved ``[sensors]`` table: positions (written or drawn), sigmas, altitudes."""
    dim = sc["dim"]
    if "positions" in t and "n" in t:
        raise ScenarioError("sensors.n: give sensors.positions or sensors.n (with sensors.box), not both")
    if "n" in t:
        positions = read_generated(t, sc)
    else:
        for key in GENERATOR_KEYS:
            if key in t:
                raise ScenarioError(f"sensors.{key}: only with sensors.n (a generated swarm)")
        if "positions" not in t:
            raise ScenarioError("sensors.positions: required key is missing "
                                "(or give sensors.n and sensors.box to draw them)")
        positions = read_matrix(t, "sensors", "positions", dim, required=True)
    n = len(positions)
    if n < dim:
        raise ScenarioError(f"sensors.positions: expected at least dim = {dim} sensors, got {n}")
    out = {"positions": positions, "sigmas": _sigmas(t, n)}
    altitudes = read_vector(t, "sensors", "altitudes", n)
    if altitudes is None and "n" in t and sc["constraint"]["kind"] == "altitude":
        altitudes = tuple(row[2] for row in positions)     # on their constraint from the start
    if altitudes is not None:
        out["altitudes"] = altitudes
    return out


def _sigmas(t, n):
    value = t.get("sigmas")
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (read_float(t, "sensors", "sigmas", low=0.0, low_open=True),) * n
    return read_vector(t, "sensors", "sigmas", n, default=(1.0,) * n, positive=True)


def read_generated(t, sc):
    """Return the drawn positions of ``[sensors]`` (a tuple of n tuples of d floats).

    ``sc`` holds the tables read so far (``dim``, ``seed``, ``target``, ``constraint``).
    """
    dim = sc["dim"]
    n = read_int(t, "sensors", "n", required=True, low=dim, high=MAX_GENERATED)
    on_constraint = read_bool(t, "sensors", "on_constraint", default=False)
    constraint = sc["constraint"]
    if on_constraint and constraint["kind"] != "ellipse":
        raise ScenarioError(f"sensors.on_constraint: only with constraint.kind = 'ellipse' "
                            f"(kind is {constraint['kind']!r})")
    if on_constraint and "box" in t:
        raise ScenarioError("sensors.box: not used with sensors.on_constraint = true "
                            "(the sensors are drawn on the ellipse)")
    if on_constraint:
        center, axes = np.array(constraint["center"]), np.array(constraint["semi_axes"])
        box, scale = None, float(axes.sum())
    else:
        box = _box(t, dim)
        scale = float(np.linalg.norm(box[:, 1] - box[:, 0]))
    target = np.array(sc["target"]["position"], dtype=float)
    rng = np.random.default_rng(np.random.SeedSequence(sc["seed"], spawn_key=(PLACEMENT_STREAM,)))

    def draw(count):
        if box is None:
            angle = 2.0 * math.pi * rng.random(count)
            return center + axes * np.column_stack([np.cos(angle), np.sin(angle)])
        return box[:, 0] + (box[:, 1] - box[:, 0]) * rng.random((count, dim))

    s = draw_positions(draw, n, target, max(MIN_RANGE, NEAR * scale),
                       "sensors.on_constraint" if box is None else "sensors.box")
    return tuple(tuple(row) for row in s.tolist())


def draw_positions(draw, n, target, near, key):
    """Return ``draw(n)``, redrawing (in order, from the same stream) the rows within ``near`` of ``target``."""
    s = draw(n)
    for _ in range(_MAX_REDRAWS):
        bad = np.flatnonzero(np.linalg.norm(s - target, axis=1) < near)
        if bad.size == 0:
            return s
        s[bad] = draw(bad.size)
    raise ScenarioError(f"{key}: cannot draw positions away from the target (every draw lands "
                        f"within {near:.3g} of it)")


def _box(t, dim):
    if "box" not in t:
        raise ScenarioError("sensors.box: required with sensors.n (one [lo, hi] per axis), "
                            "unless sensors.on_constraint = true")
    value = t["box"]
    if not isinstance(value, list) or len(value) != dim:
        raise ScenarioError(f"sensors.box: expected {dim} pairs [lo, hi], one per axis")
    out = []
    for a, pair in enumerate(value):
        ok = isinstance(pair, list) and len(pair) == 2 and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in pair)
        if not ok:
            raise ScenarioError(f"sensors.box[{a}]: expected a pair of finite numbers [lo, hi], got {pair!r}")
        if not pair[0] < pair[1]:
            raise ScenarioError(f"sensors.box[{a}]: expected lo < hi, got [{pair[0]:g}, {pair[1]:g}]")
        out.append((float(pair[0]), float(pair[1])))
    return np.array(out)
