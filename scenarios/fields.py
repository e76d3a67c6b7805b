"""Typed field readers for scenario tables: each names the key in its error.

A reader takes the table, the dotted prefix of the table and the key, and returns the
value converted to plain Python (float, int, str, tuples), or raises
:class:`ScenarioError` with a one-line message that starts with the key.

A table's validator reads its independent keys through an :class:`Errors` collector, so
that one pass reports every mistake of a file (one line each); checks that need a value
that failed are skipped (:meth:`Errors.check` before them), so no error is a
consequence of another.
"""

import difflib
import math

__all__ = [
    "MAX_LINES",
    "Errors",
    "ScenarioError",
    "check_keys",
    "describe",
    "read_bool",
    "read_choice",
    "read_float",
    "read_int",
    "read_matrix",
    "read_str",
    "read_vector",
]


#: The most error lines ``str(ScenarioError)`` shows (then "... and N more").
MAX_LINES = 20


class ScenarioError(ValueError):
    """A scenario that is malformed or impossible: one line per mistake, each naming its key.

    ``ScenarioError("a: ...")`` is one error; ``ScenarioError(["a: ...", "b: ..."])`` several.
    ``lines`` holds every line; ``str()`` joins them with newlines, at most
    :data:`MAX_LINES` of them followed by ``... and N more``.
    """

    def __init__(self, message):
        lines = [str(m) for m in message] if isinstance(message, (list, tuple)) else [str(message)]
        self.lines = tuple(lines)
        shown = lines[:MAX_LINES]
        if len(lines) > MAX_LINES:
            shown.append(f"... and {len(lines) - MAX_LINES} more")
        super().__init__("\n".join(shown))

    def one_line(self):
        """Return every error on one line, joined by ``"; "`` (for a table cell or a log row)."""
        return "; ".join(self.lines)


class Errors:
    """The errors of a validator's independent checks, collected instead of raised at the first.

    Examples
    --------
    >>> errors = Errors()
    >>> errors.read(read_int, {"a": "x"}, "t", "a")
    >>> errors.read(read_int, {"b": 2}, "t", "b")
    2
    >>> errors.lines
    ["t.a: expected an integer, got the string 'x'"]
    """

    def __init__(self):
        self.lines = []

    def read(self, reader, *args, **kwargs):
        """Return ``reader(*args, **kwargs)``, or None after recording its :class:`ScenarioError`."""
        try:
            return reader(*args, **kwargs)
        except ScenarioError as exc:
            self.lines.extend(exc.lines)
            return None

    def add(self, exc):
        """Record the lines of a :class:`ScenarioError`."""
        self.lines.extend(exc.lines)

    def __bool__(self):
        return bool(self.lines)

    def check(self):
        """Raise every error recorded so far as one :class:`ScenarioError` (nothing if none)."""
        if self.lines:
            raise ScenarioError(list(self.lines))


def _name(prefix, key):
    return f"{prefix}.{key}" if prefix else key


def check_keys(table, prefix, allowed):
    """Raise on the keys of ``table`` not in ``allowed`` (typos are errors), one line each."""
    if not isinstance(table, dict):
        raise ScenarioError(f"{prefix}: expected a table, got {describe(table)}")
    unknown = [f"{_name(prefix, key)}: unknown key ({_hint(key, allowed, prefix)})"
               for key in table if key not in allowed]
    if unknown:
        raise ScenarioError(unknown)


def _hint(key, allowed, prefix=""):
    """Return ``did you mean '<prefix>.x'?`` for a close key of ``allowed``, else the list of them.

    Examples
    --------
    >>> _hint("contorl", ("control", "network"))
    "did you mean 'control'?"
    >>> _hint("stpe", ("step", "steps"), "control")
    "did you mean 'control.step'?"
    >>> _hint("zzz", ("control", "network"))
    'expected one of: control, network'
    """
    close = difflib.get_close_matches(str(key), [str(a) for a in allowed], n=1)
    return f"did you mean {_name(prefix, close[0])!r}?" if close else f"expected one of: {', '.join(allowed)}"


def describe(value):
    """Return a short description of a TOML value for an error message."""
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return f"the number {value!r}"
    if isinstance(value, str):
        return f"the string {value!r}"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a table"
    return type(value).__name__


def _missing(table, prefix, key, required, default):
    if key in table:
        return False
    if required:
        raise ScenarioError(f"{_name(prefix, key)}: required key is missing")
    return True


def _number(value, name):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"{name}: expected a number, got {describe(value)}")
    value = float(value)
    if not math.isfinite(value):
        raise ScenarioError(f"{name}: expected a finite number, got {value}")
    return value


def read_float(table, prefix, key, *, required=False, default=None, low=None, high=None,
               low_open=False):
    """Return a finite float from ``table[key]`` within ``[low, high]`` (``(low, high]`` if ``low_open``)."""
    if _missing(table, prefix, key, required, default):
        return default
    name = _name(prefix, key)
    value = _number(table[key], name)
    if low is not None and (value < low or (low_open and value == low)):
        raise ScenarioError(f"{name}: expected a number {'>' if low_open else '>='} {low}, got {value:g}")
    if high is not None and value > high:
        raise ScenarioError(f"{name}: expected a number <= {high}, got {value:g}")
    return value


def read_int(table, prefix, key, *, required=False, default=None, low=None, high=None):
    """Return an integer from ``table[key]`` within ``[low, high]``."""
    if _missing(table, prefix, key, required, default):
        return default
    name = _name(prefix, key)
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(f"{name}: expected an integer, got {describe(value)}")
    if low is not None and value < low:
        raise ScenarioError(f"{name}: expected an integer >= {low}, got {value}")
    if high is not None and value > high:
        raise ScenarioError(f"{name}: expected an integer <= {high}, got {value}")
    return value


def read_str(table, prefix, key, *, required=False, default=None, allow_empty=False):
    """Return a string from ``table[key]``, non-empty unless ``allow_empty``."""
    if _missing(table, prefix, key, required, default):
        return default
    name = _name(prefix, key)
    value = table[key]
    if not isinstance(value, str):
        raise ScenarioError(f"{name}: expected a string, got {describe(value)}")
    if not allow_empty and not value.strip():
        raise ScenarioError(f"{name}: expected a non-empty string, got {describe(value)}")
    return value


def read_bool(table, prefix, key, *, required=False, default=None):
    """Return a boolean from ``table[key]``."""
    if _missing(table, prefix, key, required, default):
        return default
    value = table[key]
    if not isinstance(value, bool):
        raise ScenarioError(f"{_name(prefix, key)}: expected true or false, got {describe(value)}")
    return value


def read_choice(table, prefix, key, choices, *, required=False, default=None):
    """Return a string from ``table[key]`` that is one of ``choices``."""
    value = read_str(table, prefix, key, required=required, default=default)
    if value not in choices:
        raise ScenarioError(
            f"{_name(prefix, key)}: expected one of {', '.join(map(repr, choices))}, got {value!r}"
        )
    return value


def read_vector(table, prefix, key, length, *, required=False, default=None, positive=False):
    """Return a tuple of ``length`` finite floats from ``table[key]`` (any length if None)."""
    if _missing(table, prefix, key, required, default):
        return default
    return _vector(table[key], _name(prefix, key), length, positive)


def _vector(value, name, length, positive):
    if not isinstance(value, list):
        raise ScenarioError(f"{name}: expected a list of numbers, got {describe(value)}")
    if length is not None and len(value) != length:
        raise ScenarioError(f"{name}: expected {length} numbers, got {len(value)}")
    out = tuple(_number(v, f"{name}[{k}]") for k, v in enumerate(value))
    if positive:
        for k, v in enumerate(out):
            if v <= 0:
                raise ScenarioError(f"{name}[{k}]: expected a positive number, got {v:g}")
    return out


def read_matrix(table, prefix, key, cols, *, required=False, default=None, min_rows=1):
    """Return a tuple of rows, each a tuple of ``cols`` finite floats."""
    if _missing(table, prefix, key, required, default):
        return default
    name = _name(prefix, key)
    value = table[key]
    if not isinstance(value, list):
        raise ScenarioError(f"{name}: expected a list of rows, got {describe(value)}")
    if len(value) < min_rows:
        raise ScenarioError(f"{name}: expected at least {min_rows} rows, got {len(value)}")
    errors = Errors()
    rows = tuple(errors.read(_vector, row, f"{name}[{k}]", cols, False) for k, row in enumerate(value))
    errors.check()
    return rows
