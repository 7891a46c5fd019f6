"""The hardware adapter and its motor-base backends.

Only the adapter process touches hardware. Backends plug in behind :class:`~.base.MotorBase` and are
found lazily by name in :data:`BACKENDS` (as python-can's interfaces are): a backend's heavy imports
happen only when it is chosen, and a missing package is an error naming the package to install.
"""

from __future__ import annotations

import importlib

from ..errors import ConfigError
from .base import MotorBase

#: name -> (module, class, the pip extra that provides its dependencies)
BACKENDS: dict[str, tuple[str, str, str]] = {
    "sim": ("subsume.hardware.simbase", "SimBase", ""),
    "create2": ("subsume.hardware.create2", "Create2Base", "serial"),
    "odrive": ("subsume.hardware.odrive", "ODriveBase", "can"),
}


def backend_class(name: str) -> type[MotorBase]:
    if name not in BACKENDS:
        raise ConfigError(f"no hardware backend {name!r}; known: {', '.join(sorted(BACKENDS))}", entry="--backend")
    mod_name, cls_name, extra = BACKENDS[name]
    try:
        mod = importlib.import_module(mod_name)
    except ModuleNotFoundError as err:
        hint = f" (pip install 'subsume[{extra}]')" if extra else ""
        raise ConfigError(f"backend {name!r} needs the package {err.name!r}{hint}", entry="--backend") from err
    cls: type[MotorBase] = getattr(mod, cls_name)
    return cls
