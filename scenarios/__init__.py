"""Scenario files: the version-1 schema, its loader and the shipped scenarios."""

from scenarios.fields import ScenarioError
from scenarios.loader import (
    DEFAULT_SCENARIO,
    apply_override,
    dump_toml,
    find_scenario,
    list_shipped,
    load_scenario,
)
from scenarios.schema import Scenario, validate

__all__ = [
    "DEFAULT_SCENARIO",
    "Scenario",
    "ScenarioError",
    "apply_override",
    "dump_toml",
    "find_scenario",
    "list_shipped",
    "load_scenario",
    "validate",
]
