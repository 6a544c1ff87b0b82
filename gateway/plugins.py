"""The one loader of "module:Attribute" plugin targets (detectors, sources, publishers, CLI commands).

Registries are plain tables of strings (as python-can's interface table), so importing a registry never
imports a plugin: a plugin module (and its dependencies, e.g. OpenCV or asyncua) is imported only when it
is used.
"""

from __future__ import annotations

import importlib
from typing import Any


class PluginError(LookupError):
    """A registry names a target that cannot be imported or has no such attribute."""


def load(target: str) -> Any:
    """The object named by `target`, written "package.module:Attribute"."""
    module_name, sep, attr = target.partition(":")
    if not sep or not module_name or not attr:
        raise PluginError(f"plugin target {target!r} is not of the form 'package.module:Attribute'")
    module = importlib.import_module(module_name)
    try:
        return getattr(module, attr)
    except AttributeError:
        raise PluginError(f"plugin target {target!r}: module {module_name} has no {attr!r}") from None


def lookup(table: dict[str, str], name: str, what: str) -> Any:
    """Load the plugin registered as `name` in `table`; an unknown name lists the allowed ones."""
    try:
        target = table[name]
    except KeyError:
        raise ValueError(f"{what} {name!r} is unknown; allowed: {', '.join(table)}") from None
    return load(target)
