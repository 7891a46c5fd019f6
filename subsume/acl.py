"""Access rules compiled from the wiring and the deployment: deny by default, then each host's user
may say exactly what its processes say, and hear what they hear.

A hand-written deny list cannot keep up with the key scheme; the wiring already knows who may say
what. For a placed system (``subsume.deployment``) and one robot name:

- a **host** (user = the host's name, and its certificate's common name) may put the ``out`` keys of
  the modules it runs, the ``in`` keys of the sinks its mediator serves, its processes' heartbeats and
  liveliness tokens; the adapter's host also the adapter's outputs, the bus ``clock`` and ``sim/``.
  It may subscribe to what its processes read (their routes, resets, ``ctl`` of its own processes,
  ``system``, ``clock``; the adapter ``hw/estop``) and, for supervision, every heartbeat and token;
- the **operator** may put every ``ctl`` key, ``system`` (attach a layer, take it down) and
  ``hw/estop`` — a robot must be stoppable from the operator's machine — and hear everything;
- an **observer** may hear everything and say nothing.

Zenoh's ACL (1.x) filters per message kind and flow at the router that holds it: a put is checked
as it comes in from its publisher (ingress) and again as it goes out to each subscriber (egress), so
hearing a key needs both ``declare_subscriber`` in and ``put`` out. It filters only what passes
through that router: in a secure deployment every process is a client of its host's router.

With a router per host (:func:`router_rules`) each router admits its own host's processes, the
operator and the observer, and the link from every other host's router, whose subject (the far
router's certificate) may do what that router's own clients may: the far host's grant, the
operator's and the observer's. Each router checks its own clients one by one; a link carries at most
what the clients behind it were let say.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from .bus import keys
from .wiring import ROBOT, System

OPERATOR, OBSERVER = "operator", "observer"
ROUTER_PREFIX = "router-"  # a host's router: its certificate's common name (and user) is router-<host>
ADAPTER_OUTPUTS = ("sonar", "odometry", "encoders", "bump", "motors")


@dataclass
class Grant:
    """What one role may do, as key expressions."""

    put: set[str] = field(default_factory=set)  # put and delete
    hear: set[str] = field(default_factory=set)  # declare_subscriber (in) and put (out)
    tokens: set[str] = field(default_factory=set)  # liveliness tokens it may declare
    watch: set[str] = field(default_factory=set)  # liveliness subscribers and queries


def _processes(s: System, host: str) -> list[str]:
    """The bus processes ``subsume up --host`` starts there: modules, its mediator, the adapter."""
    procs = [m for m, spec in s.modules.items() if spec.host == host]
    return [*procs, f"mediator@{host}"]


def grants(s: System, robot: str = "robot") -> dict[str, Grant]:
    """Every role's grant for a placed system: one per host, the operator, the observer."""
    everything = f"{keys.root(robot)}/**"
    out: dict[str, Grant] = {}
    adapter_host = s.modules[ROBOT].host
    for host in s.hosts():
        g = Grant()
        for p in _processes(s, host):
            g.put.add(keys.status(robot, p))
            g.tokens.add(keys.alive(robot, p))
            g.hear.add(keys.control(robot, p))
            if p == ROBOT:
                g.put |= {keys.out(robot, ROBOT, port) for port in ADAPTER_OUTPUTS}
                g.put |= {keys.clock(robot), keys.sim(robot, "**")}
                g.hear.add(keys.estop(robot))
            elif not p.startswith("mediator@"):
                g.put |= {keys.out(robot, p, port) for port in s.modules[p].cls.outputs}
                g.put.add(keys.journal(robot, p))  # its steps, while a run is recorded
            if p in s.modules:
                g.hear |= set(s.routes(p).values()) | set(s.reset_keys(p))
        plan = s.mediation_plan(host)
        g.put |= set(plan.sink_keys.values())
        g.put.add(keys.status(robot, f"wires@{host}"))
        g.hear |= {keys.out(robot, *src.split(".")) for src in set(plan.feeds) | set(plan.inhibits)}
        g.hear |= {keys.system(robot), keys.clock(robot), keys.status(robot, "**")}
        g.watch.add(keys.alive(robot, "**"))  # `up` awaits and supervises its processes by liveliness
        if host == adapter_host:
            g.put.add(keys.clock(robot))
        out[host] = g
    out[OPERATOR] = Grant(
        put={keys.control(robot, "*", "*"), keys.system(robot), keys.estop(robot)},
        hear={everything},
        watch={keys.alive(robot, "**")},
    )
    out[OBSERVER] = Grant(hear={everything}, watch={keys.alive(robot, "**")})
    return out


def router_name(host: str) -> str:
    return f"{ROUTER_PREFIX}{host}"


def union(*gs: Grant) -> Grant:
    return Grant(
        put=set().union(*(g.put for g in gs)),
        hear=set().union(*(g.hear for g in gs)),
        tokens=set().union(*(g.tokens for g in gs)),
        watch=set().union(*(g.watch for g in gs)),
    )


def router_rules(gs: dict[str, Grant], host: str, robot: str = "robot") -> dict[str, Any]:
    """The ``access_control`` of ``host``'s own router: its host's processes, the operator and the
    observer as clients; each other host's router as a link that may carry what its clients may."""
    hosts = [r for r in gs if r not in (OPERATOR, OBSERVER)]
    tools = [r for r in (OPERATOR, OBSERVER) if r in gs]
    links = {router_name(h): union(gs[h], *(gs[t] for t in tools)) for h in hosts if h != host}
    return access_control(gs, robot, clients=[*([host] if host in gs else []), *tools], links=links)


def allowed(g: Grant, action: str, key: str) -> bool:
    """Whether a grant allows ``action`` ("put", "hear", "token", "watch") on ``key``."""
    exprs = {"put": g.put, "hear": g.hear, "token": g.tokens, "watch": g.watch}[action]
    return any(keys.includes(e, key) for e in exprs)


def access_control(
    gs: dict[str, Grant], robot: str = "robot", clients: list[str] | None = None, links: dict[str, Grant] | None = None
) -> dict[str, Any]:
    """A router's ``access_control`` section: deny by default, one allow rule set per role. A client's
    role is its user name *and* its certificate's common name (both must match); ``clients``: the
    roles admitted (default all). ``links``: other routers, known by their certificate's common name
    alone (the router that accepted a link has no password from it)."""
    rules: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    everything = f"{keys.root(robot)}/**"
    admitted = {r: gs[r] for r in (clients if clients is not None else gs)}
    for role, g in [*admitted.items(), *(links or {}).items()]:
        mine: list[str] = []

        def rule(
            kind: str, flows: list[str], messages: list[str], exprs: set[str], role: str = role, mine: list[str] = mine
        ) -> None:
            if exprs:
                rid = f"{role}-{kind}"
                rules.append(
                    {"id": rid, "permission": "allow", "flows": flows, "messages": messages, "key_exprs": sorted(exprs)}
                )
                mine.append(rid)

        rule("put", ["ingress"], ["put", "delete"], g.put)
        rule("hear-declare", ["ingress"], ["declare_subscriber"], g.hear)
        rule("hear", ["egress"], ["put", "delete"], g.hear)
        rule("token", ["ingress"], ["liveliness_token"], g.tokens)
        rule(
            "watch-declare", ["ingress"], ["declare_liveliness_subscriber", "liveliness_query"], g.watch
        )  # fmt: skip
        rule("watch", ["egress"], ["liveliness_token", "reply"], g.watch)
        # who listens where: a publisher sends only once it knows of a matching subscriber, and a
        # subscriber's key may be wider than anything one role may put (status/*): metadata, not data
        rule("matching", ["egress"], ["declare_subscriber"], {everything} if g.put else set())
        if links and role in links:
            subjects.append({"id": role, "cert_common_names": [role]})
        else:
            subjects.append({"id": role, "usernames": [role], "cert_common_names": [role]})
        policies.append({"id": role, "rules": mine, "subjects": [role]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }
