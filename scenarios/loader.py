"""Find, read, override and write scenario files."""

import difflib
import math
import tomllib
from importlib import resources
from pathlib import Path

from scenarios.fields import ScenarioError
from scenarios.schema import validate

__all__ = [
    "DEFAULT_SCENARIO",
    "apply_override",
    "check_unset",
    "dump_toml",
    "edited_table",
    "find_scenario",
    "list_shipped",
    "load_scenario",
    "read_scenario",
    "remove_key",
    "toml_value",
]

#: The scenario a bare ``swarm run`` runs.
DEFAULT_SCENARIO = "swarm-uav-ugv-ring-3d"


def _shipped_dir():
    return resources.files("scenarios") / "shipped"


def list_shipped():
    """Return ``[(name, description)]`` of the shipped scenarios, sorted by name."""
    out = []
    for entry in sorted(_shipped_dir().iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".toml"):
            raw = tomllib.loads(entry.read_text())
            out.append((entry.name[:-5], raw.get("description", "")))
    return out


def find_scenario(name_or_path):
    """Return the text and the source of a scenario given by path or shipped name."""
    path = Path(name_or_path)
    if path.is_file():
        return _read_text(path, str(path)), str(path)
    if path.is_dir():
        raise ScenarioError(f"scenario: {name_or_path!r} is a folder; give a scenario file (.toml) "
                            "or a shipped name (swarm list)")
    entry = _shipped_dir() / f"{name_or_path}.toml"
    if entry.is_file():
        return _read_text(entry, name_or_path), f"shipped:{name_or_path}"
    names = ", ".join(name for name, _ in list_shipped())
    raise ScenarioError(f"scenario: no file or shipped scenario named {name_or_path!r} (shipped: {names})")


def _read_text(path, shown):
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{shown}: not valid TOML (not UTF-8 text: {exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise ScenarioError(f"{shown}: cannot read the scenario ({exc.strerror})") from None


def parse_value(text):
    """Return the TOML value of ``text`` (a bare word that is no TOML value is a string)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_override(raw, assignment):
    """Apply one ``KEY=VALUE`` override (dotted key, TOML value) to a raw table in place."""
    key, sep, text = assignment.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ScenarioError(f"--set {assignment!r}: expected KEY=VALUE, e.g. control.step=0.05")
    *tables, last = key.split(".")
    node = raw
    for k, part in enumerate(tables):
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ScenarioError(f"--set {key}: {'.'.join(tables[:k + 1])} is not a table")
    node[last] = parse_value(text.strip())


def remove_key(raw, key, flag="--unset"):
    """Remove the dotted ``key`` from a raw table in place (nothing to do when it is absent).

    Raises
    ------
    ScenarioError
        When a table on the way is a value, naming ``flag`` and the key.
    """
    *tables, last = key.strip().split(".")
    node = raw
    for k, part in enumerate(tables):
        node = node.get(part)
        if node is None:
            return
        if not isinstance(node, dict):
            raise ScenarioError(f"{flag} {key}: {'.'.join(tables[:k + 1])} is not a table")
    node.pop(last, None)


def check_unset(raw, keys, overrides=()):
    """Refuse ``--unset`` keys the raw table does not have, or that ``--set`` also sets.

    An absent key is named with the closest key of its table (``did you mean``), so that a
    typo is not silently a removal of nothing.
    """
    set_keys = {a.partition("=")[0].strip() for a in overrides}
    errors = []
    for key in keys:
        *tables, last = key.strip().split(".")
        node = raw
        for part in tables:
            node = node.get(part) if isinstance(node, dict) else None
        if key.strip() in set_keys:
            errors.append(f"--unset {key}: --set also sets it; give one of the two")
        elif not isinstance(node, dict) or last not in node:
            close = difflib.get_close_matches(last, list(node) if isinstance(node, dict) else [], n=1)
            hint = f" (did you mean {'.'.join([*tables, close[0]])!r}?)" if close else ""
            errors.append(f"--unset {key}: the scenario has no such key{hint}")
    if errors:
        raise ScenarioError(errors)


def load_scenario(name_or_path, overrides=(), unset=()):
    """Return the validated :class:`~scenarios.schema.Scenario` of a file or shipped name.

    Parameters
    ----------
    name_or_path : str
        A path to a ``.toml`` file or the name of a shipped scenario.
    overrides : iterable of str
        ``KEY=VALUE`` assignments applied before validation.
    unset : iterable of str
        Dotted keys removed after the assignments (an absent key is nothing to do).

    Raises
    ------
    ScenarioError
        With a one-line message naming the offending key.
    """
    return validate(edited_table(name_or_path, overrides, unset))


def edited_table(name_or_path, overrides=(), unset=(), *, strict=False):
    """Return the raw table of a scenario with ``overrides`` applied, then the ``unset`` keys removed.

    ``strict`` (the ``--unset`` flags): refuse keys the table does not have (:func:`check_unset`).
    """
    raw = read_scenario(name_or_path)
    for assignment in overrides:
        apply_override(raw, assignment)
    if strict:
        check_unset(raw, unset, overrides)
    for key in unset:
        remove_key(raw, key)
    return raw


def read_scenario(name_or_path):
    """Return the parsed, not yet validated table of a scenario file or shipped name.

    Raises
    ------
    ScenarioError
        For a scenario that cannot be found or read, or is not valid TOML.
    """
    text, source = find_scenario(name_or_path)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML ({exc})") from None


def dump_toml(table):
    """Return the TOML text of a resolved scenario.

    Scalars and lists first, then each table as ``[a]`` (nested ones as ``[a.b]``) and
    each list of tables as ``[[a.b]]``; reading the text back with :mod:`tomllib` gives
    the same values (tuples come back as lists).

    Examples
    --------
    >>> print(dump_toml({"name": "x", "dim": 2, "control": {"step": 0.1}}), end="")
    name = "x"
    dim = 2
    <BLANKLINE>
    [control]
    step = 0.1
    """
    return "\n".join(_table_lines(table, ())) + "\n"


def toml_value(value):
    """Return the TOML text of one value, as it may follow ``KEY=`` in ``--set``.

    Examples
    --------
    >>> toml_value(0.05), toml_value("cycle"), toml_value([[0, 1], [1, 2]]), toml_value({"a": True})
    ('0.05', '"cycle"', '[[0, 1], [1, 2]]', '{a = true}')
    """
    return _value(value)


def _table_lines(table, path):
    def is_table_list(v):
        return isinstance(v, (list, tuple)) and len(v) > 0 and all(isinstance(x, dict) for x in v)

    lines = [f"{_key(k)} = {_value(v)}" for k, v in table.items()
             if not isinstance(v, dict) and not is_table_list(v)]
    for k, v in table.items():
        sub = path + (_key(k),)
        if isinstance(v, dict):
            lines.extend(["", f"[{'.'.join(sub)}]"] + _table_lines(v, sub))
        elif is_table_list(v):
            for item in v:
                lines.extend(["", f"[[{'.'.join(sub)}]]"] + _table_lines(item, sub))
    return lines


def _key(k):
    k = str(k)
    if k and all(ch.isascii() and (ch.isalnum() or ch in "-_") for ch in k):
        return k
    return _value(k)


_ESCAPES = {"\\": "\\\\", '"': '\\"', "\n": "\\n", "\t": "\\t", "\r": "\\r"}


def _escape(ch):
    if ch in _ESCAPES:
        return _ESCAPES[ch]
    return f"\\u{ord(ch):04x}" if ord(ch) < 32 or ord(ch) == 127 else ch


def _value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v) or math.isinf(v):
            raise ScenarioError(f"cannot write the non-finite number {v}")
        return repr(v)
    if isinstance(v, str):
        return '"' + "".join(_escape(ch) for ch in v) + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise ScenarioError(f"cannot write a value of type {type(v).__name__}")
