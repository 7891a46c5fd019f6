"""Two hosts for real: network namespaces joined by a veth pair, each host's share started with
`subsume up --deployment MANIFEST --host NAME` as a team would type it, the link cut, healed, slowed
and delayed while the robot drives in the suite.

The processes live for the whole module (starting 17 of them takes a while); they run under a tag of
their own, and the fixture's teardown kills whatever is left in the namespaces and removes them, on
failure too. Skipped, with the reason, where the OS refuses network namespaces (not root, no `ip`).
"""

from __future__ import annotations

import itertools
import os
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from conftest import TAG

from subsume import netns, partition, timeline

WHY_NOT = netns.available()
pytestmark = [
    pytest.mark.skipif(WHY_NOT is not None, reason=f"two-host tests need network namespaces: {WHY_NOT}"),
    pytest.mark.timeout(300),
]


@pytest.fixture(scope="module")
def hosts(tmp_path_factory: pytest.TempPathFactory) -> Iterator[partition.Deployed]:
    net = netns.TwoHosts()
    net.env[TAG] = os.environ[TAG] + "-two-hosts"  # they outlive each test on purpose; close() is their cleanup
    d = partition.Deployed(net, tmp_path_factory.mktemp("two-hosts"))
    try:
        d.start()
        yield d
    finally:
        net.close()
        for h in (net.robot, net.offboard):
            assert netns._ip("netns", "pids", h.ns).stdout.strip() == "", f"processes left in {h.ns}"


def ps_rows(out: str) -> dict[str, list[str]]:
    return {line.split()[0]: line.split() for line in out.splitlines()[1:] if line.strip() and "WIRE" not in line}


def test_a_cut_link_leaves_the_robot_on_its_own_layers_and_a_heal_rejoins_without_restarts(
    hosts: partition.Deployed,
) -> None:
    d, net = hosts, hosts.net
    d.wait_holder(0.0, "avoid.attract", {"pathplan"}, 120)  # level 2, off board, steers the robot
    before = d.rows()
    cut = d.mark("cut")
    net.cut()
    try:
        cut_off(d, cut, before)
    finally:
        net.heal()  # whatever failed, the next tests get their link back


def cut_off(d: partition.Deployed, cut: float, before: list[dict[str, Any]]) -> None:
    net, off = d.net, set(d.off_procs)
    ps = net.subsume(net.robot, "ps")
    seen = ps_rows(ps.stdout)
    for p in d.robot_procs:
        assert p in seen and "unreachable" not in seen[p] and "gone" not in seen[p], ps.stdout
    for p in d.off_procs:
        assert p in seen and "unreachable" in seen[p], ps.stdout  # shown, and as cut off, not absent
    assert seen["freespace"][2] == "offboard"
    released = d.wait_holder(cut, "avoid.attract", {"wander"}, d.T + 5)  # the suppression expires
    gone = d.wait_for(cut, 10, k="alive", up=False, proc=frozenset(off))  # the lease notices the far host
    heal = d.mark("heal")
    net.heal()
    back = d.wait_heard(d.off_procs, heal, 30)
    d.wait_holder(heal, "avoid.attract", {"pathplan"}, 90)  # level 2 takes its wire again
    end = d.mark("end")
    rows = d.rows()
    o = partition.outage(d, rows, cut, heal, end)
    assert o.restarted == [], f"robot processes restarted: {o.restarted}"
    assert o.collisions == 0
    pid0 = {r["proc"]: r["pid"] for r in before if r["k"] == "beat" and r["proc"] in off}
    pid1 = {r["proc"]: r["pid"] for r in rows if r["k"] == "beat" and r["proc"] in off and r["t"] > heal}
    assert pid0 == pid1, "off-board processes were restarted, not rejoined"
    assert released["t"] < heal and gone["t"] < heal and back > heal
    print(f"released {released['t'] - cut:.2f} s after the cut (T {d.T:g} s), {o}")


def test_a_slow_and_a_late_link_leave_level_0_untouched(hosts: partition.Deployed) -> None:
    d, net = hosts, hosts.net
    t0 = d.mark("slow")
    net.slow("256kbit")
    try:
        time.sleep(15.0)  # a window to observe under the slow link: what is measured is in the recording
    finally:
        net.unslow()
    t1 = d.mark("fast")
    late_slow = partition.lateness(d, d.rows(), t0, t1)
    relay = net.start(
        net.robot,
        [sys.executable, "-m", "subsume.netns", f"{netns.ROBOT_IP}:{partition.RELAY_PORT}", f"{netns.ROBOT_IP}:7447",
         "0.05", "0.02"],
        log=d.dir / "relay.log",
    )  # fmt: skip
    d.restart_offboard("late")
    t2 = d.mark("late")
    d.wait_holder(t2, "avoid.attract", {"pathplan"}, 90)  # level 2 steers over the late link
    # a window of control over the late link, observed in the recording from its start: 5 s more at
    # least, until ten off-board messages have crossed it
    t3, late, rows = d.wait_lateness(t2, count=10, least=5.0, timeout=60.0, mark="late end")
    # late = the robot's bus time when passed, less the off-board sender's stamp, whose clock comes
    # over the same link: both ways, at least 2 x (0.05 - 0.02) s (a direct link's is milliseconds)
    assert late and min(late) >= 0.055, f"messages over a 50 +- 20 ms-each-way link came {late} s late"
    for name, a, b in (("slow", t0, t1), ("late", t2, t3)):
        beats = sorted(r["t"] for r in rows if r["k"] == "beat" and r["proc"] == "feelforce" and a <= r["t"] <= b)
        gaps = [y - x for x, y in itertools.pairwise(beats)]
        assert beats and max(gaps, default=0) < 1.0, f"level 0 went quiet on the {name} link: gaps {gaps}"
    o = partition.outage(d, rows, t0, t3, t3)
    assert o.collisions == 0 and o.restarted == []
    net.stop(relay)
    d.restart_offboard("direct")
    print(f"slow: {len(late_slow)} level-2 messages; late: median {sorted(late)[len(late) // 2]:.3f} s")


def test_the_tools_work_across_hosts(hosts: partition.Deployed) -> None:
    d, net = hosts, hosts.net
    for here, there, machine in ((net.robot, "freespace", "workstation"), (net.offboard, "feelforce", "robot-pc")):
        ps = net.subsume(here, "ps")
        row = ps_rows(ps.stdout)[there]
        assert row[2] in ("robot", "offboard") and row[3] == machine, ps.stdout
    w = net.subsume(net.offboard, "wires")
    assert "avoid.attract" in w.stdout and "robot" in w.stdout, w.stdout
    e = net.subsume(net.robot, "echo", "freespace.freeway", "-n", "1")  # off board -> robot
    assert e.returncode == 0 and "goal" in e.stdout, e.stdout + e.stderr
    e = net.subsume(net.offboard, "echo", "robot.odometry", "-n", "1")  # robot -> off board
    assert e.returncode == 0 and "odometry" in e.stdout, e.stdout + e.stderr
    t = time.monotonic()
    k = net.subsume(net.robot, "kill", "giveup")  # typed on the robot, obeyed on the workstation
    assert k.returncode == 0, k.stdout + k.stderr
    d.wait_for(t, 15, k="alive", up=False, proc="giveup")
    assert Path(d.dir / "logs-offboard").is_dir()
    assert timeline.first(d.rows(), t, k="alive", up=False, proc=frozenset(d.robot_procs)) is None


def test_the_same_secured_with_a_router_per_host_cut_and_healed(tmp_path: Path) -> None:
    """The secure deployment over the two hosts: an mTLS router with the access rules compiled for it
    on each host, the workstation's linked to the robot's; every process a client of its own host's
    router. A cut leaves the robot on its own layers exactly as in the plain deployment (the robot's
    wires never leave its router): the hold is released one time constant after the cut; after the
    heal the routers re-link and the same processes steer again."""
    net = netns.TwoHosts("sec")
    net.env[TAG] = os.environ[TAG] + "-two-hosts"
    try:
        d = partition.Deployed(net, tmp_path, secure=True)
        d.start()
        d.wait_holder(0.0, "avoid.attract", {"pathplan"}, 120)
        cut = d.mark("cut")
        net.cut()
        released = d.wait_holder(cut, "avoid.attract", {"wander"}, d.T + 5)
        heal = d.mark("heal")
        net.heal()
        d.wait_heard(d.off_procs, heal, 60)
        d.wait_holder(heal, "avoid.attract", {"pathplan"}, 90)
        o = partition.outage(d, d.rows(), cut, heal, d.mark("end"))
        assert o.collisions == 0 and o.restarted == [] and released["t"] < heal
        print(f"secure, a router per host: released {released['t'] - cut:.2f} s after the cut (T {d.T:g} s); {o}")
    finally:
        net.close()
