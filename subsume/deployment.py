"""Deployments: where a control system's processes run, apart from the wiring that says what they are.

The same ``explore`` runs on one host (the quick start) or split over a robot and a workstation, and
no wiring file changes: a *manifest* names the hosts, how each joins the bus, and which layers or
single modules run where. Everything not assigned, and always the hardware adapter, runs on the
robot's host::

    description = "explore over a robot and an off-board workstation"
    system = "explore"                       # the system it deploys, unless told another
    robot = "robot"                          # the host of the adapter and of all not assigned below

    [hosts.robot]
    router = true                            # `subsume up --host robot` starts the router here,
    listen = ["tcp/10.77.0.1:7447"]          # listening on these endpoints (and on loopback)

    [hosts.offboard]
    router = true
    listen = ["tcp/10.77.0.2:7447"]
    connect = ["tcp/10.77.0.1:7447"]         # its router links to the robot's
    layers = ["explore"]                     # every module these layers define runs here
    modules = []                             # and single modules, by name

Each host's processes are Zenoh peers on that host's router (``router = true``), or, without one,
join with the host's ``mode``, ``connect``, ``listen`` and ``zenoh_config`` (a path relative to the
manifest). A secure host runs its router from a file (``router_config``, what ``subsume deploy
secure`` writes: mTLS, users, the access rules) and its processes are clients of it by
``zenoh_config``. One mediator per host mediates the wires whose sinks run there, so a cut link costs each
side only what came from the other.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .bus import config as busconfig
from .bus import keys
from .errors import ConfigError

if TYPE_CHECKING:
    from .wiring import System

ENV, ENV_HOST = busconfig.ENV_DEPLOYMENT, busconfig.ENV_DEPLOYMENT_HOST
SINGLE_HOST = "robot"  # the one host of a system run without a manifest
HOST_KEYS = ("router", "router_config", "mode", "listen", "connect", "zenoh_config", "layers", "modules", "description")


@dataclass
class Host:
    name: str
    router: bool = False
    router_config: str | None = None  # the router's own Zenoh config (a secure router); implies router
    mode: str | None = None
    listen: list[str] = field(default_factory=list)
    connect: list[str] = field(default_factory=list)
    zenoh_config: str | None = None
    layers: list[str] = field(default_factory=list)
    modules: list[str] = field(default_factory=list)
    description: str = ""


@dataclass
class Deployment:
    file: str
    robot: str
    hosts: dict[str, Host]
    description: str = ""
    system: str | None = None

    def host_of(self, system: System, module: str) -> str:
        """The host a module of ``system`` runs on."""
        spec = system.modules[module]
        for h in self.hosts.values():
            if module in h.modules or spec.layer in h.layers:
                return h.name
        return self.robot

    def apply(self, system: System, strict: bool = True) -> System:
        """Give every module of ``system`` its host (in place). ``strict``: a layer or module the manifest
        names that the system lacks is an error (not so for a process re-routed to a lower system)."""
        from .wiring import ROBOT

        layers = set(system.layers)
        for h in self.hosts.values():
            for i, layer in enumerate(h.layers):
                if strict and layer not in layers:
                    raise ConfigError(
                        f"system {system.name!r} has no layer {layer!r}; its layers are {', '.join(system.layers)}",
                        file=self.file,
                        entry=f"hosts.{h.name}.layers[{i}]",
                    )
            for i, m in enumerate(h.modules):
                if m == ROBOT:
                    raise ConfigError(
                        f"the hardware adapter runs on the robot's host {self.robot!r}, where the motors are",
                        file=self.file,
                        entry=f"hosts.{h.name}.modules[{i}]",
                    )
                if strict and m not in system.modules:
                    names = ", ".join(n for n in system.modules if n != ROBOT)
                    raise ConfigError(
                        f"system {system.name!r} has no module {m!r}; it has {names}",
                        file=self.file,
                        entry=f"hosts.{h.name}.modules[{i}]",
                    )
        for name, spec in system.modules.items():
            spec.host = self.robot if name == ROBOT else self.host_of(system, name)
        return system

    def settings(self, host: str) -> busconfig.BusSettings:
        """How ``host``'s processes join the bus: its router on loopback, else its own entries (the
        manifest's alone: the environment does not change what a manifest says)."""
        h = self.hosts[host]
        if h.router_config:
            return busconfig.resolve(config_file=h.zenoh_config, env={})
        if h.router:
            return busconfig.resolve(connect=[busconfig.DEFAULT_ROUTER], env={})
        return busconfig.resolve(config_file=h.zenoh_config, mode=h.mode, connect=h.connect, listen=h.listen, env={})


def _strings(v: Any, file: str, entry: str) -> list[str]:
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        raise ConfigError(f"expected a list of strings, got {v!r}", file=file, entry=entry)
    return list(v)


def _config_file(spec: dict[str, Any], key: str, manifest: str | Path, entry: str) -> str | None:
    """A Zenoh config file the manifest names, relative to the manifest."""
    v = spec.get(key)
    if v is None:
        return None
    if not isinstance(v, str):
        raise ConfigError(f"{key} must be a path", file=str(manifest), entry=entry)
    p = Path(v) if Path(v).is_absolute() else Path(manifest).parent / v
    if not p.is_file():
        raise ConfigError(f"Zenoh config file {str(p)!r} not found", file=str(manifest), entry=entry)
    return str(p)


def load(path: str | Path) -> Deployment:
    """Read and check a manifest on its own (against a system: :meth:`Deployment.apply`)."""
    f = str(path)
    try:
        data = tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ConfigError("no such deployment manifest", file=f) from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"not valid TOML: {err}", file=f) from None
    except OSError as err:
        raise ConfigError(f"cannot read: {err.strerror}", file=f) from None
    for k in data:
        if k not in ("description", "system", "robot", "hosts"):
            raise ConfigError(f"unknown key {k!r}; expected description, system, robot, hosts", file=f, entry=k)
    system = data.get("system")
    if system is not None and not isinstance(system, str):
        raise ConfigError("system must be a system's name or wiring file", file=f, entry="system")
    raw = data.get("hosts")
    if not isinstance(raw, dict) or not raw:
        raise ConfigError("a manifest names its hosts: [hosts.NAME] tables", file=f, entry="hosts")
    hosts: dict[str, Host] = {}
    owner: dict[str, str] = {}  # a layer or module -> the host that claimed it first
    for name, spec in raw.items():
        entry = f"hosts.{name}"
        try:
            keys.check_name(name, "host name")
        except ConfigError as err:
            raise ConfigError(str(err), file=f, entry=entry) from None
        if not isinstance(spec, dict):
            raise ConfigError("must be a table", file=f, entry=entry)
        for k in spec:
            if k not in HOST_KEYS:
                raise ConfigError(f"unknown key {k!r}; expected one of {', '.join(HOST_KEYS)}", file=f, entry=entry)
        h = Host(name)
        router = spec.get("router", False)
        if not isinstance(router, bool):
            raise ConfigError(f"router must be true or false, got {router!r}", file=f, entry=f"{entry}.router")
        h.router = router
        mode = spec.get("mode")
        if mode is not None and mode not in busconfig.MODES:
            raise ConfigError(
                f"Zenoh mode {mode!r} is not one of {', '.join(busconfig.MODES)}", file=f, entry=f"{entry}.mode"
            )
        h.mode = mode
        h.listen = _strings(spec.get("listen", []), f, f"{entry}.listen")
        h.connect = _strings(spec.get("connect", []), f, f"{entry}.connect")
        h.zenoh_config = _config_file(spec, "zenoh_config", path, f"{entry}.zenoh_config")
        h.router_config = _config_file(spec, "router_config", path, f"{entry}.router_config")
        if h.router and not h.listen and not h.router_config:
            raise ConfigError(
                "a host with a router says where it listens for the other hosts (listen = [...])",
                file=f,
                entry=f"{entry}.listen",
            )
        if h.router_config:
            h.router = True
            if not h.zenoh_config:
                raise ConfigError(
                    "a host whose router has its own config says how its processes join it (zenoh_config = ...)",
                    file=f,
                    entry=f"{entry}.zenoh_config",
                )
        h.layers = _strings(spec.get("layers", []), f, f"{entry}.layers")
        h.modules = _strings(spec.get("modules", []), f, f"{entry}.modules")
        for what, items in (("layer", h.layers), ("module", h.modules)):
            for i, item in enumerate(items):
                key = f"{what}:{item}"
                if key in owner:
                    raise ConfigError(
                        f"{what} {item!r} is assigned twice: to {owner[key]!r} and to {name!r}",
                        file=f,
                        entry=f"{entry}.{what}s[{i}]",
                    )
                owner[key] = name
        h.description = str(spec.get("description", ""))
        hosts[name] = h
    robot = data.get("robot", SINGLE_HOST if SINGLE_HOST in hosts else next(iter(hosts)))
    if robot not in hosts:
        raise ConfigError(f"robot = {robot!r} is not one of the hosts ({', '.join(hosts)})", file=f, entry="robot")
    return Deployment(f, robot, hosts, str(data.get("description", "")), system)


def host_or_error(dep: Deployment | None, host: str, entry: str = "--host") -> str:
    """``host`` if the deployment (or, without one, the single host) has it; else a ConfigError."""
    names = list(dep.hosts) if dep is not None else [SINGLE_HOST]
    if host not in names:
        where = f"the hosts of {dep.file} are" if dep is not None else "without --deployment the one host is"
        raise ConfigError(f"no host {host!r}: {where} {', '.join(names)}", entry=entry)
    return host


@dataclass(frozen=True)
class Crossing:
    """A message path from one host to another: ``source`` feeds (``wire``), suppresses, inhibits or
    resets ``sink``, through the sink host's mediator (``via``) when the sink is mediated."""

    source: str
    sink: str
    source_host: str
    sink_host: str
    how: str  # "wire", "suppress", "inhibit" or "reset"
    via: str | None = None


def crossings(system: System) -> list[Crossing]:
    """What crosses hosts in a placed system, sorted by sink."""
    host = {m: s.host for m, s in system.modules.items()}
    out: set[Crossing] = set()

    def add(src: str, sink: str, how: str, via: str | None) -> None:
        a, b = host[src.split(".")[0]], host[sink.split(".")[0]]
        if a != b:
            out.add(Crossing(src, sink, a, b, how, via))

    for sink, inp in system.inputs.items():
        via = f"mediator@{host[sink.split('.')[0]]}" if system.is_mediated(sink) else None
        if inp.original:
            add(inp.original, sink, "wire", via)
        for sup in inp.suppressors:
            add(sup.by, sink, "suppress", via)
        for src in inp.sources():
            for inh in system.inhibitors.get(src, []):
                add(inh.by, sink, "inhibit", via)
    for r in system.resets:
        add(r.by, f"{r.module}.reset", "reset", None)
    return sorted(out, key=lambda c: (c.sink, c.source))
