"""Behaviour modules, one small file each, and the control systems (``systems/*.toml``) built of them.

A node is found by name: ``feelforce`` is the Module subclass defined in ``subsume/nodes/feelforce.py``.
A node of your own is named ``package.module:Class``.
"""

from __future__ import annotations

import importlib
import inspect

from ..errors import ConfigError
from .module import Module

#: Nodes that are not files of this folder.
SPECIAL = {"robot": "subsume.hardware.ports:Robot"}


def load_node(name: str) -> type[Module]:
    """The Module class called ``name``; a ConfigError naming it if there is none."""
    target = SPECIAL.get(name, name)
    if ":" in target:
        mod_name, _, cls_name = target.partition(":")
    else:
        if not target.replace("_", "").isalnum():
            raise ConfigError(f"{name!r} is not a node name", entry=name)
        mod_name, cls_name = f"subsume.nodes.{target}", ""
    try:
        mod = importlib.import_module(mod_name)
    except ModuleNotFoundError as err:
        if err.name and mod_name.startswith(err.name):
            raise ConfigError(f"there is no node {name!r} (no module {mod_name})", entry=name) from None
        raise
    if cls_name:
        cls = getattr(mod, cls_name, None)
    else:
        found = [
            c
            for _, c in inspect.getmembers(mod, inspect.isclass)
            if issubclass(c, Module) and c is not Module and c.__module__ == mod.__name__
        ]
        cls = found[0] if len(found) == 1 else None
    if not (isinstance(cls, type) and issubclass(cls, Module)):
        raise ConfigError(f"{target} does not define exactly one Module subclass", entry=name)
    return cls
