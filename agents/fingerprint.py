"""The fingerprint of a resolved scenario, so that every role of a run runs the same one.

In a multi-machine run each agent loads its own scenario file. An agent's READY carries
one 32-bit hash per key of its resolved scenario (``"control.step"``, ...; the name and
the description left out); the monitor compares them with its own and names the keys
whose values differ (:func:`differing_keys`). 32-bit integers travel exactly as float64.
"""

import hashlib
import json

__all__ = ["IGNORED", "differing_keys", "fingerprint", "mismatch_reason"]

#: Keys that may differ between the files of one run.
IGNORED = ("name", "description")


def _leaves(table, prefix=""):
    for key in sorted(table):
        value, dotted = table[key], f"{prefix}{key}"
        if isinstance(value, dict):
            yield from _leaves(value, dotted + ".")
        else:
            yield dotted, value


def _hash(key, value):
    text = json.dumps([key, value], sort_keys=True, default=repr)
    return int.from_bytes(hashlib.blake2b(text.encode(), digest_size=4).digest(), "little")


def fingerprint(resolved):
    """Return the sorted hashes of every ``(key, value)`` of a resolved scenario, as floats.

    >>> fingerprint({"control": {"step": 0.1}}) == fingerprint({"control": {"step": 0.1}, "name": "b"})
    True
    >>> fingerprint({"control": {"step": 0.1}}) == fingerprint({"control": {"step": 0.2}})
    False
    """
    return sorted(float(_hash(k, v)) for k, v in _leaves(resolved) if k not in IGNORED)


def differing_keys(resolved, theirs):
    """Return the keys of ``resolved`` whose ``(key, value)`` is not in the fingerprint ``theirs``.

    An empty list with fingerprints that differ means the other side has extra keys.

    >>> differing_keys({"control": {"step": 0.1, "steps": 5}}, fingerprint({"control": {"step": 50, "steps": 5}}))
    ['control.step']
    """
    theirs = set(float(h) for h in theirs)
    return [k for k, v in _leaves(resolved) if k not in IGNORED and float(_hash(k, v)) not in theirs]


def mismatch_reason(resolved, sender, theirs):
    """Return the one-line reason of agent ``sender`` running another scenario than ``resolved``.

    >>> mismatch_reason({"control": {"step": 0.1}}, 2, fingerprint({"control": {"step": 50.0}}))
    'agent 2 runs another scenario than the monitor: control.step differs (the monitor has control.step = 0.1); start every role with the same scenario file'
    """
    keys = differing_keys(resolved, theirs)
    if not keys:
        return (f"agent {sender} runs another scenario than the monitor: it has keys the monitor's "
                "does not; start every role with the same scenario file")
    values = []
    for key in keys[:3]:
        value = resolved
        for part in key.split("."):
            value = value[part]
        values.append(f"{key} = {value!r}")
    verb = "differs" if len(keys) == 1 else "differ"
    return (f"agent {sender} runs another scenario than the monitor: {', '.join(keys[:3])}"
            f"{' ...' if len(keys) > 3 else ''} {verb} (the monitor has {', '.join(values)}); "
            "start every role with the same scenario file")
