"""Control systems as data: layers of modules and wires in TOML files.

A layer file adds modules and wires to the layers it ``extends`` and may suppress or inhibit their
wires; it never edits them. A system is its top layer file with everything below it::

    layer = "wander"                 # this layer's name
    extends = "level0"               # the layer(s) below: a name in the search path or a path
    description = "..."
    priority = "normal"              # its modules' CPU priority: "normal" or "realtime" (level 0's)

    [modules.wander]                 # a module instance; node defaults to the instance name
    node = "wander"
    params = { period = 10.0 }
    restart = "never"                # supervision by `subsume up`: never, on-failure, always
    priority = "normal"              # or "realtime" (SCHED_FIFO); default: the layer's priority

    [[wire]]                         # a source port feeding one or more sink ports
    from = "wander.attract"
    to = ["avoid.attract"]

    [[suppress]]                     # by's messages replace the wire into `at` for T seconds
    at = "turn.heading"
    by = "avoid.heading"
    T = 0.5

    [[inhibit]]                      # for T after each message of `by`, output `at` sends nothing
    at = "wander.attract"
    by = "whenlook.inhibit"
    T = 4.0

    [[reset]]                        # each message of `by` resets `module` to state nil
    by = "giveup.stop"
    module = "pathplan"

The module ``robot`` is always there: it is the hardware adapter (``subsume.hardware.ports``).
Where modules run is not the wiring's business but a deployment's (``subsume.deployment``): without
one, every process runs on the one host ``robot``.
Priority: a suppressor in a higher layer wins over one in a lower layer.
"""

from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .bus import keys
from .bus.mediation import MediatedInput, Plan
from .bus.messages import Message
from .errors import ConfigError
from .nodes import load_node
from .nodes.module import Module

SYSTEMS_DIR = Path(__file__).resolve().parent / "nodes" / "systems"
ENV_PATH = "SUBSUME_SYSTEMS_PATH"
DEFAULT_HOST = "robot"
RESTART_POLICIES = ("never", "on-failure", "always")
PRIORITIES = ("normal", "realtime")  # see subsume.realtime
ROBOT = "robot"


@dataclass
class ModuleSpec:
    name: str
    node: str
    cls: type[Module]
    params: dict[str, Any]
    host: str
    layer: str
    file: str
    restart: str = "never"
    priority: str = "normal"


@dataclass(frozen=True)
class Suppressor:
    by: str
    T: float
    layer: str


@dataclass(frozen=True)
class Inhibitor:
    by: str
    T: float
    layer: str


@dataclass
class Input:
    """Everything that feeds one sink port: its original source and the nodes acting on the wire."""

    sink: str
    kind: type[Message]
    original: str | None = None
    suppressors: list[Suppressor] = field(default_factory=list)  # lowest priority first

    def sources(self) -> list[str]:
        return ([self.original] if self.original else []) + [s.by for s in self.suppressors]


@dataclass
class Reset:
    by: str
    module: str
    layer: str


@dataclass
class System:
    name: str
    robot: str
    layers: list[str]
    files: list[str]
    modules: dict[str, ModuleSpec]
    inputs: dict[str, Input]
    inhibitors: dict[str, list[Inhibitor]]  # output port -> inhibitors on it
    resets: list[Reset]

    def is_mediated(self, sink: str) -> bool:
        inp = self.inputs.get(sink)
        if inp is None:
            return False
        return bool(inp.suppressors) or any(self.inhibitors.get(s) for s in inp.sources())

    def route(self, sink: str) -> str | None:
        """The key the sink subscribes to: the mediator's ``in`` key, or the source's ``out`` key."""
        inp = self.inputs.get(sink)
        if inp is None:
            return None
        mod, port = sink.split(".")
        if self.is_mediated(sink):
            return keys.mediated(self.robot, mod, port)
        if inp.original is None:
            return None
        smod, sport = inp.original.split(".")
        return keys.out(self.robot, smod, sport)

    def routes(self, module: str) -> dict[str, str]:
        """Input port → key for every connected input of ``module``."""
        spec = self.modules[module]
        out = {}
        for port in spec.cls.inputs:
            key = self.route(f"{module}.{port}")
            if key:
                out[port] = key
        return out

    def reset_keys(self, module: str) -> list[str]:
        return [keys.out(self.robot, *r.by.split(".")) for r in self.resets if r.module == module]

    def mediated_inputs(self, host: str | None = None) -> list[Input]:
        """The mediated inputs whose sinks run on ``host`` (all hosts if None)."""
        return [
            inp
            for sink, inp in self.inputs.items()
            if self.is_mediated(sink) and (host is None or self.modules[sink.split(".")[0]].host == host)
        ]

    def mediation_plan(self, host: str | None) -> Plan:
        """What the mediator of ``host`` does (every host if None)."""
        p = Plan()
        for inp in self.mediated_inputs(host):
            mi = MediatedInput.build(inp.sink, inp.original, [(s.by, s.T) for s in inp.suppressors])
            p.inputs[inp.sink] = mi
            mod, port = inp.sink.split(".")
            p.sink_keys[inp.sink] = keys.mediated(self.robot, mod, port)
            p.kinds[inp.sink] = inp.kind.kind
            for src in inp.sources():
                p.feeds.setdefault(src, []).append(inp.sink)
                for inh in self.inhibitors.get(src, []):
                    if (src, inh.T) not in p.inhibits.get(inh.by, []):
                        p.inhibits.setdefault(inh.by, []).append((src, inh.T))
        return p

    def hosts(self) -> list[str]:
        return sorted({m.host for m in self.modules.values()})


def search_path() -> list[Path]:
    extra = [Path(p) for p in os.environ.get(ENV_PATH, "").split(os.pathsep) if p]
    return [*extra, SYSTEMS_DIR]


def find(name: str, relative_to: Path | None = None) -> Path:
    """A layer file by path or by name in the search path."""
    cands = []
    p = Path(name)
    if p.suffix == ".toml" or os.sep in name:
        cands.append(p if p.is_absolute() or relative_to is None else relative_to / p)
        cands.append(p)
    else:
        if relative_to is not None:
            cands.append(relative_to / f"{name}.toml")
        cands += [d / f"{name}.toml" for d in search_path()]
    for c in cands:
        if c.is_file():
            return c
    raise FileNotFoundError(name)


def available() -> list[str]:
    names = set()
    for d in search_path():
        if d.is_dir():
            names |= {f.stem for f in d.glob("*.toml")}
    return sorted(names)


def load(name: str, robot: str = "robot", deployment: str | None = None) -> System:
    """Load and check a system, placed on the hosts of a ``deployment`` manifest if one is given (its
    path; else ``$SUBSUME_DEPLOYMENT``, which a deployment's processes inherit, leniently: a process
    re-routed to the system below may find layers named that it lacks); any problem is a ConfigError
    naming the file and the entry."""
    from . import deployment as deploy

    try:
        path = find(name)
    except FileNotFoundError:
        raise ConfigError(f"no system {name!r}; known systems: {', '.join(available())}", entry=name) from None
    builder = _Builder(robot)
    builder.add_file(path, [])
    system = builder.finish(path.stem)
    if deployment:
        deploy.load(deployment).apply(system)
    elif os.environ.get(deploy.ENV):
        deploy.load(os.environ[deploy.ENV]).apply(system, strict=False)
    return system


def below_file(name: str) -> str:
    """The wiring file of the system under a layer: the one layer file it extends."""
    try:
        path = find(name)
    except FileNotFoundError:
        raise ConfigError(f"no layer {name!r}; known: {', '.join(available())}", entry=name) from None
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, OSError) as err:
        raise ConfigError(f"cannot read: {err}", file=str(path)) from None
    ext = data.get("extends", [])
    ext = [ext] if isinstance(ext, str) else ext
    if len(ext) != 1 or not isinstance(ext[0], str):
        raise ConfigError(
            "a layer taken down or attached live must extend exactly one layer", file=str(path), entry="extends"
        )
    try:
        return str(find(ext[0], path.parent).resolve())
    except FileNotFoundError:
        raise ConfigError(f"cannot find the layer {ext[0]!r} it extends", file=str(path), entry="extends") from None


def layer_modules(name: str) -> list[str]:
    """The modules a layer file itself defines (not those of the layers below)."""
    path = find(name)
    data = tomllib.loads(path.read_text())
    return list(data.get("modules", {}))


class _Builder:
    def __init__(self, robot: str) -> None:
        self.robot = keys.check_name(robot, "robot name")
        self.files: list[str] = []
        self.layers: list[str] = []
        self.modules: dict[str, ModuleSpec] = {}
        self.inputs: dict[str, Input] = {}
        self.inhibitors: dict[str, list[Inhibitor]] = {}
        self.resets: list[Reset] = []
        self._add_robot()

    def _add_robot(self) -> None:
        cls = load_node(ROBOT)
        self.modules[ROBOT] = ModuleSpec(ROBOT, ROBOT, cls, {}, DEFAULT_HOST, "hardware", "(built in)")

    def add_file(self, path: Path, stack: list[Path]) -> None:
        path = path.resolve()
        if str(path) in self.files:
            return  # a layer included twice (diamond) is the same layer
        if path in stack:
            chain = " -> ".join(p.name for p in [*stack, path])
            raise ConfigError(f"extends forms a cycle: {chain}", file=str(path), entry="extends")
        try:
            data = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"not valid TOML: {err}", file=str(path)) from None
        except OSError as err:
            raise ConfigError(f"cannot read: {err.strerror}", file=str(path)) from None
        f = str(path)
        known = {"layer", "extends", "description", "priority", "modules", "wire", "suppress", "inhibit", "reset"}
        for k in data:
            if k not in known:
                raise ConfigError(f"unknown key {k!r}; expected one of {sorted(known)}", file=f, entry=k)
        ext = data.get("extends", [])
        for e in [ext] if isinstance(ext, str) else ext:
            if not isinstance(e, str):
                raise ConfigError("extends must be a name or a list of names", file=f, entry="extends")
            try:
                below = find(e, path.parent)
            except FileNotFoundError:
                raise ConfigError(
                    f"cannot find the layer {e!r} it extends (looked beside the file and in "
                    f"{', '.join(str(d) for d in search_path())})",
                    file=f,
                    entry="extends",
                ) from None
            self.add_file(below, [*stack, path])
        layer = data.get("layer", path.stem)
        if not isinstance(layer, str):
            raise ConfigError("layer must be a string", file=f, entry="layer")
        if layer in self.layers:
            raise ConfigError(f"layer name {layer!r} is used twice", file=f, entry="layer")
        self.layers.append(layer)
        self.files.append(f)
        priority = self._priority(data.get("priority", "normal"), f, "priority")
        self._modules(data.get("modules", {}), layer, priority, f)
        for i, w in enumerate(self._tables(data, "wire", f)):
            self._wire(w, f, f"wire[{i}]")
        for i, s in enumerate(self._tables(data, "suppress", f)):
            self._suppress(s, layer, f, f"suppress[{i}]")
        for i, s in enumerate(self._tables(data, "inhibit", f)):
            self._inhibit(s, layer, f, f"inhibit[{i}]")
        for i, s in enumerate(self._tables(data, "reset", f)):
            self._reset(s, layer, f, f"reset[{i}]")

    @staticmethod
    def _tables(data: dict[str, Any], key: str, f: str) -> list[dict[str, Any]]:
        v = data.get(key, [])
        if not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
            raise ConfigError(f"{key} must be an array of tables ([[{key}]])", file=f, entry=key)
        return v

    @staticmethod
    def _priority(v: Any, f: str, entry: str) -> str:
        if v not in PRIORITIES:
            raise ConfigError(f"priority {v!r}: expected one of {', '.join(PRIORITIES)}", file=f, entry=entry)
        return str(v)

    def _modules(self, mods: Any, layer: str, priority: str, f: str) -> None:
        if not isinstance(mods, dict):
            raise ConfigError("modules must be a table of [modules.NAME]", file=f, entry="modules")
        for name, spec in mods.items():
            entry = f"modules.{name}"
            try:
                keys.check_name(name, "module name")
            except ConfigError as err:
                raise ConfigError(str(err), file=f, entry=entry) from None
            if not isinstance(spec, dict):
                raise ConfigError("must be a table", file=f, entry=entry)
            if name in self.modules:
                other = self.modules[name]
                raise ConfigError(
                    f"module {name!r} is already defined in layer {other.layer!r} ({other.file})",
                    file=f,
                    entry=entry,
                )
            for k in spec:
                if k == "host":
                    raise ConfigError(
                        "where a module runs belongs to a deployment, not to the wiring: assign it to a host "
                        "in a deployment manifest (deploy/README.md) and drop `host` here",
                        file=f,
                        entry=f"{entry}.host",
                    )
                if k not in ("node", "params", "restart", "priority"):
                    raise ConfigError(f"unknown key {k!r} (node, params, restart, priority)", file=f, entry=entry)
            node = spec.get("node", name)
            if not isinstance(node, str):
                raise ConfigError("node must be a node name", file=f, entry=f"{entry}.node")
            try:
                cls = load_node(node)
            except ConfigError as err:
                raise ConfigError(str(err).split(": ", 1)[-1], file=f, entry=f"{entry}.node") from None
            params = spec.get("params", {})
            if not isinstance(params, dict):
                raise ConfigError("params must be a table", file=f, entry=f"{entry}.params")
            try:
                cls.make_params(params)
            except ConfigError as err:
                raise ConfigError(str(err).split(": ", 1)[-1], file=f, entry=f"{entry}.params") from None
            restart = spec.get("restart", "never")
            if restart not in RESTART_POLICIES:
                raise ConfigError(
                    f"restart {restart!r}: expected one of {', '.join(RESTART_POLICIES)}",
                    file=f,
                    entry=f"{entry}.restart",
                )
            prio = self._priority(spec.get("priority", priority), f, f"{entry}.priority")
            self.modules[name] = ModuleSpec(name, node, cls, dict(params), DEFAULT_HOST, layer, f, restart, prio)

    def _port(self, ref: Any, direction: str, f: str, entry: str) -> tuple[str, type[Message]]:
        if not isinstance(ref, str) or ref.count(".") != 1:
            raise ConfigError(f"{ref!r} is not a port: write MODULE.PORT", file=f, entry=entry)
        mod, port = ref.split(".")
        spec = self.modules.get(mod)
        if spec is None:
            raise ConfigError(
                f"module {mod!r} is not defined in this layer or below (modules: {', '.join(sorted(self.modules))})",
                file=f,
                entry=entry,
            )
        ports = spec.cls.outputs if direction == "output" else spec.cls.inputs
        if port not in ports:
            raise ConfigError(
                f"{spec.node} has no {direction} {port!r}; its {direction}s are {', '.join(sorted(ports)) or 'none'}",
                file=f,
                entry=entry,
            )
        return ref, ports[port]

    def _float(self, v: Any, f: str, entry: str) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"time constant must be a number of seconds, got {v!r}", file=f, entry=entry)
        if not v > 0 or v != v or v == float("inf"):
            raise ConfigError(f"time constant must be > 0 and finite, got {v!r}", file=f, entry=entry)
        return float(v)

    def _wire(self, w: dict[str, Any], f: str, entry: str) -> None:
        src, stype = self._port(w.get("from"), "output", f, f"{entry}.from")
        to = w.get("to")
        sinks = [to] if isinstance(to, str) else to
        if not isinstance(sinks, list) or not sinks:
            raise ConfigError("to must be a port or a list of ports", file=f, entry=f"{entry}.to")
        for j, s in enumerate(sinks):
            sink, ktype = self._port(s, "input", f, f"{entry}.to[{j}]")
            if ktype is not stype:
                raise ConfigError(
                    f"{src} sends {stype.kind} but {sink} takes {ktype.kind}",
                    file=f,
                    entry=f"{entry}.to[{j}]",
                )
            inp = self.inputs.setdefault(sink, Input(sink, ktype))
            if inp.original is not None:
                raise ConfigError(
                    f"{sink} is already fed by {inp.original}; a second source needs a [[suppress]] node",
                    file=f,
                    entry=f"{entry}.to[{j}]",
                )
            inp.original = src

    def _suppress(self, s: dict[str, Any], layer: str, f: str, entry: str) -> None:
        sink, ktype = self._port(s.get("at"), "input", f, f"{entry}.at")
        by, btype = self._port(s.get("by"), "output", f, f"{entry}.by")
        T = self._float(s.get("T"), f, f"{entry}.T")
        if btype is not ktype:
            raise ConfigError(f"{by} sends {btype.kind} but {sink} takes {ktype.kind}", file=f, entry=f"{entry}.by")
        inp = self.inputs.setdefault(sink, Input(sink, ktype))
        if by in inp.sources():
            raise ConfigError(f"{by} already feeds {sink}", file=f, entry=f"{entry}.by")
        if by.split(".")[0] == sink.split(".")[0]:
            raise ConfigError(f"{by} cannot suppress its own module's input {sink}", file=f, entry=entry)
        inp.suppressors.append(Suppressor(by, T, layer))

    def _inhibit(self, s: dict[str, Any], layer: str, f: str, entry: str) -> None:
        at, _ = self._port(s.get("at"), "output", f, f"{entry}.at")
        by, _ = self._port(s.get("by"), "output", f, f"{entry}.by")
        T = self._float(s.get("T"), f, f"{entry}.T")
        self.inhibitors.setdefault(at, []).append(Inhibitor(by, T, layer))

    def _reset(self, s: dict[str, Any], layer: str, f: str, entry: str) -> None:
        by, _ = self._port(s.get("by"), "output", f, f"{entry}.by")
        mod = s.get("module")
        if mod not in self.modules:
            raise ConfigError(f"module {mod!r} is not defined", file=f, entry=f"{entry}.module")
        self.resets.append(Reset(by, mod, layer))

    def finish(self, name: str) -> System:
        self._check_cycles()
        return System(
            name, self.robot, self.layers, self.files, self.modules, self.inputs, self.inhibitors, self.resets
        )

    def _check_cycles(self) -> None:
        """A suppression cycle: module A suppresses a wire into B while B (transitively) suppresses A."""
        edges: dict[str, set[str]] = {}
        where: dict[tuple[str, str], str] = {}
        for sink, inp in self.inputs.items():
            for s in inp.suppressors:
                a, b = s.by.split(".")[0], sink.split(".")[0]
                edges.setdefault(a, set()).add(b)
                where[(a, b)] = self.modules[a].file
        state: dict[str, int] = {}

        def visit(n: str, path: list[str]) -> None:
            state[n] = 1
            for m in sorted(edges.get(n, ())):
                if state.get(m) == 1:
                    cyc = [*path[path.index(m) :], m] if m in path else [n, m]
                    raise ConfigError(
                        f"suppression cycle: {' suppresses '.join(cyc)}",
                        file=where[(n, m)],
                        entry="suppress",
                    )
                if state.get(m) is None:
                    visit(m, [*path, m])
            state[n] = 2

        for n in sorted(edges):
            if state.get(n) is None:
                visit(n, [n])
