"""A secure deployment, probed: a real router from the generated config (real TLS, certificates made
here, users with generated passwords, the access rules compiled from the wiring), and for every role
and every key class of the scheme a put and a subscription, whose outcome must be exactly the
compiled rules — and never the leaks a hand-written deny list let through."""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from conftest import ROOT, TAG, Procs, free_port, wait_listening

from subsume import acl, certs, secure, wiring
from subsume.bus import keys
from subsume.bus.config import BusSettings
from subsume.bus.session import Bus
from subsume.errors import BusError

pytestmark = pytest.mark.timeout(180)
MANIFEST = ROOT / "deploy" / "explore-two-hosts.toml"
R = "robot"
KEYS = {  # a key of every class of the scheme: each level's out, in, ctl, status, clock, sim, hw, system
    "level 0 out": keys.out(R, "collide", "halt"),
    "level 0 out (force)": keys.out(R, "feelforce", "force"),
    "level 1 out": keys.out(R, "avoid", "heading"),
    "level 2 out": keys.out(R, "pathplan", "attract"),
    "adapter out": keys.out(R, "robot", "sonar"),
    "mediated in, motors": keys.mediated(R, "turn", "heading"),
    "mediated in, level 1": keys.mediated(R, "avoid", "attract"),
    "ctl level 0": keys.control(R, "turn", "kill"),
    "ctl level 2": keys.control(R, "pathplan", "kill"),
    "ctl mediator": keys.control(R, "mediator@robot", "kill"),
    "status adapter": keys.status(R, "robot"),
    "status level 2": keys.status(R, "pathplan"),
    "clock": keys.clock(R),
    "sim": keys.sim(R, "pose"),
    "hw estop": keys.estop(R),
    "system": keys.system(R),
}
OUTSIDE = "elsewhere/anything"


@pytest.fixture(scope="module")
def deployment(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """One secure router that every role is a client of."""
    d = tmp_path_factory.mktemp("secure")
    s = wiring.load("explore", deployment=str(MANIFEST))
    gs = acl.grants(s, R)
    m = certs.make(d, list(gs), ["127.0.0.1", "localhost"])
    port = free_port()
    ep = f"tls/127.0.0.1:{port}"
    rc = secure.write(
        d / "router.json5",
        secure.router_config([ep], m["ca"], m["router"].key, m["router"].cert, m["users"], acl.access_control(gs)),
    )
    procs = Procs(port)
    procs.env[TAG] = os.environ[TAG] + "-secure-router"  # it serves the whole module; closed below
    procs.start("router", "--zenoh-config", str(rc))
    wait_listening(port)
    try:
        yield {"dir": d, "grants": gs, "certs": m, "endpoint": ep, "endpoints": {}, "procs": procs}
    finally:
        procs.close()


# who is a client of which router when each host has its own: the tools on either side
AT = {"robot": "robot", "operator": "robot", "offboard": "offboard", "observer": "offboard"}


@pytest.fixture(scope="module")
def per_host(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """A secure router per host, linked by mTLS, each with the rules `router_rules` compiles for it:
    the robot's processes and the operator on the robot's, the workstation's and the observer on
    the workstation's — every probe between them crosses the link."""
    d = tmp_path_factory.mktemp("secure-per-host")
    s = wiring.load("explore", deployment=str(MANIFEST))
    gs = acl.grants(s, R)
    m = certs.make(d, list(gs), ["127.0.0.1"], {"robot": ["127.0.0.1"], "offboard": ["127.0.0.1"]})
    ports = {h: free_port() for h in ("robot", "offboard")}
    ep = {h: f"tls/127.0.0.1:{p}" for h, p in ports.items()}
    procs = Procs(ports["robot"])
    procs.env[TAG] = os.environ[TAG] + "-secure-routers"
    try:
        for h, other in (("robot", None), ("offboard", "robot")):
            name = acl.router_name(h)
            mat = m["routers"][h]
            cfg = secure.router_config(
                [ep[h]], m["ca"], mat.key, mat.cert, m["users"], acl.router_rules(gs, h),
                connect=[ep[other]] if other else None, user=name, password=m["passwords"][name],
            )  # fmt: skip
            rc = secure.write(d / f"router-{h}.json5", cfg)
            procs.start("router", "--zenoh-config", str(rc))
            wait_listening(ports[h])
        endpoints = {role: ep[h] for role, h in AT.items()}
        yield {"dir": d, "grants": gs, "certs": m, "endpoint": ep["robot"], "endpoints": endpoints, "procs": procs}
    finally:
        procs.close()


def client(dep: dict[str, Any], role: str, *, password: str | None = None, material: Any = "own") -> Bus:
    m = dep["certs"]
    mat = m["roles"][role] if material == "own" else material
    cfg = secure.client_config(
        [dep["endpoints"].get(role, dep["endpoint"])],
        m["ca"],
        mat.key if mat else None,
        mat.cert if mat else None,
        role,
        m["passwords"][role] if password is None else password,
    )
    path = secure.write(dep["dir"] / f"client-{role}-{time.monotonic_ns()}.json5", cfg)
    return Bus.open(BusSettings(config_file=str(path)))


@pytest.mark.parametrize("routers", ["one router", "a router per host"])
def test_every_role_may_put_and_hear_exactly_what_the_wiring_gives_it(
    routers: str, request: pytest.FixtureRequest
) -> None:
    deployment = request.getfixturevalue("deployment" if routers == "one router" else "per_host")
    gs: dict[str, acl.Grant] = deployment["grants"]
    roles = sorted(gs)
    buses = {r: client(deployment, r) for r in roles}
    try:
        heard: dict[tuple[str, str], set[str]] = {}  # (listener, key) -> the roles whose put it heard
        lock = threading.Lock()
        for r, b in buses.items():
            for k in [*KEYS.values(), OUTSIDE]:

                def on(key: str, payload: bytes, r: str = r, k: str = k) -> None:
                    with lock:
                        heard.setdefault((r, k), set()).add(payload.decode())

                b.subscribe(k, on)
        time.sleep(1.0)  # subscriptions spread to the router (a denied one never does: nothing to await)
        for r, b in buses.items():
            for k in [*KEYS.values(), OUTSIDE]:
                b.put(k, r.encode(), block=True)
        time.sleep(1.0)  # the deliveries that are allowed arrive within this; the others never do
        wrong = []
        for listener in roles:
            for k in [*KEYS.values(), OUTSIDE]:
                for speaker in (x for x in roles if x != listener):  # a session hears itself locally
                    allowed = acl.allowed(gs[speaker], "put", k) and acl.allowed(gs[listener], "hear", k)
                    got = speaker in heard.get((listener, k), set())
                    if allowed != got:
                        wrong.append(f"{speaker} -> {listener} on {k}: {'heard' if got else 'not heard'}")
        assert not wrong, "\n".join(wrong)
    finally:
        for b in buses.values():
            b.close()
    # what the hand-written deny list let through: the compiled rules refuse it
    off = gs["offboard"]
    for k in (
        KEYS["mediated in, motors"], keys.mediated(R, "forward", "distance"), KEYS["level 0 out"],
        keys.out(R, "runaway", "heading"), KEYS["level 0 out (force)"], KEYS["system"],
        KEYS["ctl mediator"], keys.control(R, "avoid", "kill"), KEYS["status adapter"], KEYS["hw estop"],
    ):  # fmt: skip
        assert not acl.allowed(off, "put", k), k
    assert acl.allowed(off, "put", KEYS["level 2 out"]) and acl.allowed(off, "hear", keys.out(R, "robot", "sonar"))
    assert all(not acl.allowed(gs["observer"], "put", k) for k in KEYS.values())
    assert acl.allowed(gs["operator"], "put", KEYS["hw estop"]) and acl.allowed(gs["operator"], "put", KEYS["system"])
    assert not acl.allowed(gs["robot"], "put", KEYS["level 2 out"])


@pytest.mark.parametrize("routers", ["one router", "a router per host"])
def test_liveliness_tokens_follow_the_rules_too(routers: str, request: pytest.FixtureRequest) -> None:
    deployment = request.getfixturevalue("deployment" if routers == "one router" else "per_host")
    gs: dict[str, acl.Grant] = deployment["grants"]
    watcher = client(deployment, "observer")
    seen: set[str] = set()
    watcher.watch_alive(keys.alive(R), lambda k, up: seen.add(k) if up else None)
    buses = {r: client(deployment, r) for r in ("robot", "offboard")}
    try:
        for b in buses.values():
            for p in ("feelforce", "pathplan"):
                b.token(keys.alive(R, p))
        time.sleep(1.0)  # tokens that are allowed reach the watcher within this
        for who in buses:
            for p in ("feelforce", "pathplan"):
                assert acl.allowed(gs[who], "token", keys.alive(R, p)) == (
                    p == ("feelforce" if who == "robot" else "pathplan")
                )
        assert seen == {keys.alive(R, "feelforce"), keys.alive(R, "pathplan")}
    finally:
        for b in [*buses.values(), watcher]:
            b.close()


@pytest.mark.parametrize("how", ["wrong password", "no certificate", "another CA", "expired"])
def test_a_client_without_the_right_credentials_is_refused(deployment: dict[str, Any], how: str) -> None:
    d: Path = deployment["dir"]
    if how == "wrong password":
        kw: dict[str, Any] = {"password": "guess"}
    elif how == "no certificate":
        kw = {"material": None}
    elif how == "another CA":
        kw = {"material": certs.Authority(d / "other").issue("robot")}
    else:  # the right CA and name, out of date
        kw = {"material": deployment["certs"]["authority"].issue("robot", expired=True, stem="robot-expired")}
    with pytest.raises(BusError):
        client(deployment, "robot", **kw).close()


def test_the_generated_files_are_owner_only(deployment: dict[str, Any]) -> None:
    d: Path = deployment["dir"]
    for f in ["users.txt", "ca.pem", "router-key.pem", "robot-key.pem", "router.json5"]:
        assert (d / f).stat().st_mode & 0o077 == 0, f


def test_the_shipped_secure_example_is_what_the_commands_make_of_the_wiring(tmp_path: Path) -> None:
    """deploy/secure/ is generated, not written by hand: a change of the wiring must regenerate it."""
    import subprocess
    import sys

    shipped = ROOT / "deploy" / "secure"
    args = ["deploy", "secure", "deploy/explore-two-hosts.toml", "--certs", "/etc/subsume/tls", "--example", "-o"]
    r = subprocess.run(
        [sys.executable, "-m", "subsume", *args, str(tmp_path)], capture_output=True, text=True, timeout=60, cwd=ROOT
    )
    assert r.returncode == 0, r.stderr
    made = sorted(p.name for p in tmp_path.glob("*.json5"))
    assert made == sorted(p.name for p in shipped.glob("*.json5"))
    for name in made:
        again = f"subsume {' '.join(args)} deploy/secure"
        assert (tmp_path / name).read_text() == (shipped / name).read_text(), f"{name} is out of date: {again}"


def test_the_robot_drives_on_while_the_off_board_user_floods_every_key_it_may_not_use(
    deployment: dict[str, Any], tmp_path: Path
) -> None:
    """explore over the secure router, both hosts' shares started as a team would (every process a
    client with its host's certificate and password); the off-board user floods every denied key
    with garbage and with well-formed forgeries: none reaches the robot, which keeps driving."""
    from subsume.bus.messages import Halt, Header, Heading, Signal, Status, decode, encode

    m = deployment["certs"]
    cfg = {}
    for role in ("robot", "offboard", "observer"):
        mat = m["roles"][role]
        c = secure.client_config([deployment["endpoint"]], m["ca"], mat.key, mat.cert, role, m["passwords"][role])
        cfg[role] = secure.write(tmp_path / f"{role}.json5", c)
    manifest = tmp_path / "secure.toml"
    manifest.write_text(
        f'system = "explore"\n[hosts.robot]\nzenoh_config = "{cfg["robot"]}"\n'
        f'[hosts.offboard]\nzenoh_config = "{cfg["offboard"]}"\nlayers = ["explore"]\n'
    )
    procs = Procs(free_port())
    procs.env.pop("SUBSUME_ZENOH_CONNECT")
    watcher = client(deployment, "observer")
    counters: dict[str, dict[str, float]] = {}

    def on_status(_k: str, payload: bytes) -> None:
        _, st = decode(payload)
        if isinstance(st, Status):
            counters[st.module] = dict(st.counters)

    truth: list[float] = []  # the simulator's ground-truth collision count

    def on_truth(_k: str, payload: bytes) -> None:
        _, pose = decode(payload)
        truth.append(pose.s)  # type: ignore[attr-defined]

    watcher.subscribe(keys.status(R), on_status)
    watcher.subscribe(keys.sim(R, "pose"), on_truth)
    flood = None
    try:
        for host in ("robot", "offboard"):
            procs.start("up", "explore", "--deployment", str(manifest), "--host", host, "--speed", "2")
        deadline = time.monotonic() + 90
        while not {"robot", "feelforce", "pathplan", "mediator@robot"} <= set(counters):
            assert time.monotonic() < deadline, f"not up over the secure router: heard {sorted(counters)}"
            time.sleep(0.2)  # heartbeats come every 0.2 s: wait for both hosts' first
        before = dict(counters["robot"]), dict(counters["mediator@robot"])
        flood = client(deployment, "offboard")
        denied = [k for k in KEYS.values() if not acl.allowed(deployment["grants"]["offboard"], "put", k)]
        forged = {
            KEYS["mediated in, motors"]: encode(Heading(3.0, 2.0), Header("avoid", 10**6, 0.0, 1)),
            KEYS["level 0 out"]: encode(Halt(False), Header("collide", 10**6, 0.0, 1)),
            KEYS["ctl mediator"]: encode(Signal(0.0), Header("cli", 10**6, 0.0, 1)),
        }
        end = time.monotonic() + 10.0
        while time.monotonic() < end:
            for k in denied:
                flood.put(k, forged.get(k, b"\xc1garbage"))
            time.sleep(0.01)  # ~100 floods a second on each denied key
        time.sleep(1.0)  # heartbeats after the flood
        robot, med = counters["robot"], counters["mediator@robot"]
        assert robot["drops"] == before[0]["drops"] and med["drops"] == before[1]["drops"], "a denied put got through"
        assert med["passed"] > before[1]["passed"], "the robot's mediator stopped passing its layers' commands"
        assert truth and max(truth) == 0, "the robot collided"
    finally:
        if flood is not None:
            flood.close()
        watcher.close()
        procs.close()


def test_the_secure_manifest_places_the_layers_as_the_one_its_rules_are_compiled_from() -> None:
    a = wiring.load("explore", deployment=str(MANIFEST))
    b = wiring.load("explore", deployment=str(ROOT / "deploy" / "explore-secure.toml"))
    assert acl.access_control(acl.grants(a)) == acl.access_control(acl.grants(b))


def test_deploy_secure_refuses_an_endpoint_a_secure_router_cannot_use(procs: Procs, tmp_path: Path) -> None:
    m = tmp_path / "m.toml"
    m.write_text('system = "explore"\n[hosts.robot]\nrouter = true\nlisten = ["udp/10.0.0.1:7447"]\n')
    r = procs.run("deploy", "secure", str(m), "--certs", str(tmp_path), "--example", "-o", str(tmp_path / "out"))
    assert r.returncode == 2, r.stderr
    assert f"{m}: hosts.robot.listen[0]" in r.stderr and "not a tcp/ or tls/ endpoint" in r.stderr, r.stderr


def test_certs_and_configs_from_a_manifest_give_each_host_a_router_linked_as_the_manifest_links_them(
    procs: Procs, tmp_path: Path
) -> None:
    """`deploy certs --deployment` then `deploy secure`: each router's certificate is valid where the
    manifest has it listen; the workstation's router links to the robot's with its own password."""
    import json

    from cryptography import x509

    tls, out = tmp_path / "tls", tmp_path / "secure"
    for args in (
        ("deploy", "certs", str(tls), "--deployment", str(MANIFEST)),
        ("deploy", "secure", str(MANIFEST), "--certs", str(tls), "-o", str(out)),
    ):
        r = procs.run(*args)
        assert r.returncode == 0, r.stderr
    cert = x509.load_pem_x509_certificate((tls / "router-robot-cert.pem").read_bytes())
    sans = {
        str(a)
        for a in cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value.get_values_for_type(
            x509.IPAddress
        )
    }
    assert {"10.77.0.1", "127.0.0.1"} <= sans
    users = dict(line.split(":", 1) for line in (tls / "users.txt").read_text().splitlines())
    off = json.loads((out / "router-offboard.json5").read_text())
    assert off["connect"]["endpoints"] == ["tls/10.77.0.1:7447"]
    assert off["transport"]["auth"]["usrpwd"]["user"] == "router-offboard"
    assert off["transport"]["auth"]["usrpwd"]["password"] == users["router-offboard"]
    rob = json.loads((out / "router-robot.json5").read_text())
    assert "connect" not in rob and rob["listen"]["endpoints"] == ["tls/10.77.0.1:7447", "tls/127.0.0.1:7447"]
    link = next(s for s in rob["access_control"]["subjects"] if s["id"] == "router-offboard")
    assert link == {"id": "router-offboard", "cert_common_names": ["router-offboard"]}
    assert {s["id"] for s in rob["access_control"]["subjects"]} == {"robot", "operator", "observer", "router-offboard"}
    assert json.loads((out / "offboard.json5").read_text())["connect"]["endpoints"] == ["tls/127.0.0.1:7447"]


def test_a_secure_host_starts_its_own_router_and_records_every_key_as_the_observer(
    procs: Procs, tmp_path: Path
) -> None:
    """`up --deployment` on a host with `router_config` starts that secure router first and its
    processes as its clients; `--record` needs the observer's config (a host's own role hears only
    what its processes read) and then keeps every module's outputs and journal."""
    import signal

    from subsume import record

    port = free_port()
    plain, tls, sec = tmp_path / "m.toml", tmp_path / "tls", tmp_path / "sec"
    plain.write_text(f'system = "explore"\n[hosts.robot]\nrouter = true\nlisten = ["tcp/127.0.0.1:{port}"]\n')
    for args in (
        ("deploy", "certs", str(tls), "--deployment", str(plain)),
        ("deploy", "secure", str(plain), "--certs", str(tls), "-o", str(sec), "--port", str(port)),
    ):
        r = procs.run(*args)
        assert r.returncode == 0, r.stderr
    manifest = tmp_path / "secure.toml"
    manifest.write_text(
        f'system = "explore"\n[hosts.robot]\nrouter_config = "{sec / "router-robot.json5"}"\n'
        f'zenoh_config = "{sec / "robot.json5"}"\n'
    )
    run = tmp_path / "run.mcap"
    env = {"SUBSUME_ZENOH_CONNECT": ""}  # the manifest says how this host joins
    up = ["up", "explore", "--deployment", str(manifest), "--host", "robot", "--record", str(run)]
    r = procs.run(*up, env=env)
    assert r.returncode == 2 and "--record-config" in r.stderr and "observer" in r.stderr, r.stderr
    p = procs.start(*up, "--record-config", str(sec / "observer.json5"), "--speed", "2", env=env)
    wait_listening(port)
    observer = Bus.open(BusSettings(config_file=str(sec / "observer.json5")))
    heard = threading.Event()
    observer.subscribe(keys.journal(R, "pathplan"), lambda _k, _p: heard.set())
    try:
        assert heard.wait(90), "level 2 never stepped over the secure router"
    finally:
        observer.close()
        p.send_signal(signal.SIGINT)
        p.wait(60)
    ks = {m["key"] for m in record.read(run)[0]}
    for k in (keys.out(R, "pathplan", "attract"), keys.out(R, "robot", "sonar"), keys.journal(R, "feelforce")):
        assert k in ks, sorted(ks)
