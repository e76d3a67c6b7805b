"""The scenario of a Python call: a shipped name, a path, a dict of tables or a Scenario, plus ``set``.

``set`` maps dotted keys to values the way ``--set KEY=VALUE`` does: a ``str`` is the text
after ``=`` (read as a TOML value, a bare word staying a string), any other value is
written as its TOML text first, and ``None`` removes the key. Every override goes through
:func:`scenarios.loader.apply_override`, and every scenario through the same validation as
``swarm run``, so a mistake gives the command's own one-line message.
"""

import hashlib
import os
import tomllib
from collections.abc import Mapping
from pathlib import Path

__all__ = ["override_text", "override_texts", "raw_table", "resolve", "sweep_source"]

_KINDS = "a shipped name, a path to a .toml file, a dict of scenario tables or a scenarios.Scenario"


def _plain(value):
    """Return ``value`` with numpy arrays and scalars as lists and Python numbers, tuples as lists."""
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    tolist = getattr(value, "tolist", None)
    return _plain(tolist()) if callable(tolist) and not isinstance(value, str) else value


def _items(overrides):
    """Return the ``(key, value)`` pairs of ``set``, each key checked."""
    if overrides is None:
        return []
    if not isinstance(overrides, Mapping):
        raise TypeError(f"set: expected a mapping of dotted keys to values, got {type(overrides).__name__}")
    for key in overrides:
        if not isinstance(key, str):
            raise TypeError(f"set: keys are dotted strings such as 'control.step', got {key!r}")
        if "=" in key or not key.strip():
            raise ValueError(f"set: {key!r} is not a dotted key such as 'control.step'")
    return list(overrides.items())


def override_text(key, value):
    """Return the ``KEY=VALUE`` text of one override (``value`` not None)."""
    from scenarios import ScenarioError
    from scenarios.loader import toml_value

    if isinstance(value, str):
        return f"{key}={value}"
    try:
        return f"{key}={toml_value(_plain(value))}"
    except ScenarioError as exc:
        raise ScenarioError(f"--set {key}: {exc}") from None


def override_texts(overrides):
    """Return ``set`` as ``KEY=VALUE`` texts, or None when it removes a key (no text says that)."""
    items = _items(overrides)
    if any(value is None for _, value in items):
        return None
    return [override_text(key, value) for key, value in items]


def _base_table(scenario):
    """Return a fresh raw table of ``scenario`` (a name, a path, a dict or a Scenario)."""
    from scenarios import Scenario, dump_toml
    from scenarios.loader import read_scenario

    if isinstance(scenario, (str, os.PathLike)):
        return read_scenario(os.fspath(scenario))
    if isinstance(scenario, Scenario):
        return tomllib.loads(dump_toml(scenario.resolved))
    if isinstance(scenario, Mapping):
        # Through the TOML text: the tables a file of the same content would give.
        return tomllib.loads(dump_toml(_plain(scenario)))
    raise TypeError(f"scenario: expected {_KINDS}, got {type(scenario).__name__}")


def raw_table(scenario, overrides=None):
    """Return the raw (not validated) table of ``scenario`` with ``overrides`` (``set``) applied."""
    from scenarios import apply_override
    from scenarios.loader import remove_key

    items = _items(overrides)
    raw = _base_table(scenario)
    for key, value in items:
        if value is None:
            remove_key(raw, key, flag="--set")
        else:
            apply_override(raw, override_text(key, value))
    return raw


def resolve(scenario, overrides=None):
    """Return the validated :class:`scenarios.Scenario` of ``scenario`` with ``overrides`` applied.

    Raises
    ------
    scenarios.ScenarioError
        With the message ``swarm run`` prints for the same scenario and ``--set`` flags.
    TypeError
        For a ``scenario`` or ``set`` of another type.
    """
    from scenarios import Scenario, validate

    if isinstance(scenario, Scenario) and not overrides:
        return scenario
    return validate(raw_table(scenario, overrides))


def sweep_source(scenario, overrides, folder):
    """Return ``(scenario reference, KEY=VALUE overrides)`` that ``run_sweep`` takes.

    A name or a path with overrides that only set keys is passed as it is; anything else
    (a dict, a Scenario, a removed key) is written to ``folder/scenario-<hash>.toml``, named
    by its content so that a rerun of the same sweep resumes it.
    """
    from scenarios import dump_toml

    texts = override_texts(overrides)
    if isinstance(scenario, (str, os.PathLike)) and texts is not None:
        return os.fspath(scenario), texts
    text = dump_toml(raw_table(scenario, overrides))
    path = Path(folder) / f"scenario-{hashlib.sha1(text.encode()).hexdigest()[:10]}.toml"
    Path(folder).mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return str(path), []
