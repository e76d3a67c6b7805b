"""The combinations of a sweep: ``--vary KEY=V1,V2,…`` flags and their Cartesian product.

The value :data:`NONE` (the bare word ``none``) removes the key for that row, as
``--unset`` does for every row; the TOML string ``'"none"'`` is the word itself.
"""

import hashlib
import itertools
import re

from scenarios import ScenarioError

__all__ = ["NONE", "Combination", "combinations", "parse_vary", "split_values"]

_OPEN, _CLOSE = "[{", "]}"
#: The ``--vary`` value that removes the key for its row.
NONE = "none"


def split_values(text):
    """Return the comma-separated values of ``text``, commas inside ``[]``, ``{}`` or quotes kept.

    Examples
    --------
    >>> split_values("cycle,grid")
    ['cycle', 'grid']
    >>> split_values("[[0,1],[1,2]],[[0,2]]")
    ['[[0,1],[1,2]]', '[[0,2]]']
    """
    out, depth, quote, start = [], 0, None, 0
    for k, ch in enumerate(text):
        if quote:
            quote = None if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in _OPEN:
            depth += 1
        elif ch in _CLOSE:
            depth -= 1
        elif ch == "," and depth == 0:
            out.append(text[start:k].strip())
            start = k + 1
    out.append(text[start:].strip())
    return out


def parse_vary(items):
    """Return ``[(key, [value text, …]), …]`` of the ``--vary`` flags, in their order.

    Raises
    ------
    ScenarioError
        For a flag that is not ``KEY=V1,V2,…``, an empty value or a key varied twice.
    """
    out, seen = [], set()
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key or not re.fullmatch(r"[A-Za-z0-9_.\[\]]+", key):
            raise ScenarioError(f"--vary {item!r}: expected KEY=V1,V2,..., e.g. network.graph=cycle,grid")
        values = split_values(text)
        if any(not v for v in values):
            raise ScenarioError(f"--vary {key}: an empty value in {text!r}")
        if key in seen:
            raise ScenarioError(f"--vary {key}: the key is varied twice")
        seen.add(key)
        out.append((key, values))
    if not out:
        raise ScenarioError("--vary: at least one KEY=V1,V2,... is needed")
    return out


class Combination:
    """One combination of values: its place in the product, its overrides and its folder name.

    Parameters
    ----------
    index : int
    values : dict str -> str
        Key -> value text, in the order of the ``--vary`` flags.
    """

    def __init__(self, index, values):
        self.index, self.values = index, dict(values)

    @property
    def key(self):
        """Return the tuple of value texts that identifies this combination in ``sweep.csv``."""
        return tuple(self.values.values())

    def overrides(self):
        """Return the ``KEY=VALUE`` overrides of this combination (not the keys it removes)."""
        return [f"{k}={v}" for k, v in self.values.items() if v != NONE]

    def unset(self):
        """Return the keys this combination removes (its :data:`NONE` values)."""
        return [k for k, v in self.values.items() if v == NONE]

    def label(self):
        """Return the combination as ``KEY=VALUE, …`` for a message."""
        return ", ".join(f"{k}={v}" for k, v in self.values.items())

    def folder(self):
        """Return a folder name made of the values (a hash stands in for long or odd ones)."""
        slug = "_".join(f"{k.rsplit('.', 1)[-1]}-{v}" for k, v in self.values.items())
        slug = re.sub(r"[^A-Za-z0-9._=-]+", "", slug)
        if len(slug) > 80 or not slug:
            digest = hashlib.sha1(repr(self.key).encode()).hexdigest()[:10]
            slug = f"{slug[:60]}-{digest}"
        return f"{self.index:04d}-{slug}"


def combinations(varied):
    """Return every :class:`Combination` of ``[(key, values), …]``, first key slowest."""
    keys = [k for k, _ in varied]
    return [Combination(i, zip(keys, values))
            for i, values in enumerate(itertools.product(*(v for _, v in varied)))]
