"""Deployment manifests: where a system's processes run, checked against the system, planned, and
refused with the file and the entry when wrong."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from subsume import deployment, wiring
from subsume.errors import ConfigError

DEPLOY = Path(__file__).resolve().parent.parent / "deploy"
TWO = DEPLOY / "explore-two-hosts.toml"


def subsume(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "subsume", *args], capture_output=True, text=True, timeout=60)


def test_the_shipped_manifest_puts_level_2_off_board_and_keeps_the_rest_on_the_robot() -> None:
    s = wiring.load("explore", deployment=str(TWO))
    hosts = {m: spec.host for m, spec in s.modules.items()}
    assert hosts["robot"] == "robot" and hosts["feelforce"] == hosts["avoid"] == hosts["wander"] == "robot"
    assert hosts["pathplan"] == hosts["look"] == hosts["whenlook"] == "offboard"
    # the robot's mediator mediates the robot's sinks, even those suppressed from off board
    assert {i.sink for i in s.mediated_inputs("robot")} == {"turn.heading", "avoid.attract"}
    assert s.mediated_inputs("offboard") == []
    cross = {(c.source, c.sink, c.how) for c in deployment.crossings(s)}
    assert ("pathplan.attract", "avoid.attract", "suppress") in cross
    assert ("whenlook.inhibit", "avoid.attract", "inhibit") in cross
    assert ("robot.sonar", "freespace.sonar", "wire") in cross
    assert not any(c.sink.startswith(("turn.", "forward.")) for c in deployment.crossings(s))  # level 0 is local


def test_without_a_manifest_everything_runs_on_the_one_host() -> None:
    s = wiring.load("explore")
    assert s.hosts() == ["robot"] and deployment.crossings(s) == []


def test_deploy_plan_prints_each_hosts_processes_the_crossings_and_the_mediators() -> None:
    r = subsume("deploy", "plan", str(TWO))
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "host robot:" in out and "host offboard:" in out
    robot_part, off_part = out.split("host offboard:")[0], out.split("host offboard:")[1].split("crossing")[0]
    assert "mediator@robot" in robot_part and "robot (the hardware adapter)" in robot_part
    assert "pathplan" in off_part and "feelforce" not in off_part
    assert "mediates avoid.attract ← wander.attract, suppressed by pathplan.attract (T 3 s)" in robot_part
    assert f"subsume up explore --deployment {TWO} --host offboard" in off_part
    assert "pathplan.attract" in out.split("crossing hosts")[1]


SHIPPED_ROUTER = DEPLOY / "secure" / "router-robot.json5"
BAD = {
    "unknown host key": ("[hosts.robot]\nrouters = true\n", "hosts.robot", "unknown key 'routers'"),
    "a module twice": (
        '[hosts.robot]\n[hosts.a]\nmodules = ["look"]\n[hosts.b]\nmodules = ["look"]\n',
        "hosts.b.modules[0]",
        "assigned twice",
    ),
    "the adapter off the robot": (
        '[hosts.robot]\n[hosts.off]\nmodules = ["robot"]\n',
        "hosts.off.modules[0]",
        "the hardware adapter runs on the robot's host",
    ),
    "a layer that is not there": (
        '[hosts.robot]\n[hosts.off]\nlayers = ["nolayer"]\n',
        "hosts.off.layers[0]",
        "has no layer 'nolayer'",
    ),
    "a module that is not there": (
        '[hosts.robot]\n[hosts.off]\nmodules = ["ghost"]\n',
        "hosts.off.modules[0]",
        "has no module 'ghost'",
    ),
    "robot not a host": ('robot = "base"\n[hosts.robot]\n', "robot", "'base' is not one of the hosts"),
    "a router nowhere to listen": ("[hosts.robot]\nrouter = true\n", "hosts.robot.listen", "says where it listens"),
    "a secure router's config missing": (
        '[hosts.robot]\nrouter_config = "nowhere.json5"\n',
        "hosts.robot.router_config",
        "not found",
    ),
    "a secure router, its processes' config not said": (
        f'[hosts.robot]\nrouter_config = "{SHIPPED_ROUTER}"\n',
        "hosts.robot.zenoh_config",
        "how its processes join",
    ),
    "a bad mode": ('[hosts.robot]\nmode = "star"\n', "hosts.robot.mode", "'star' is not one of"),
    "no hosts": ('system = "explore"\n', "hosts", "names its hosts"),
}


@pytest.mark.parametrize("case", sorted(BAD), ids=lambda c: c.replace(" ", "-"))
def test_a_wrong_manifest_names_the_file_and_the_entry(case: str, tmp_path: Path) -> None:
    text, entry, why = BAD[case]
    path = tmp_path / "m.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as e:
        wiring.load("explore", deployment=str(path))
    assert f"{path}: {entry}: " in str(e.value) and why in str(e.value)


def test_check_and_up_exit_2_on_a_wrong_manifest_and_an_unknown_host(tmp_path: Path) -> None:
    bad = tmp_path / "m.toml"
    bad.write_text('[hosts.robot]\n[hosts.off]\nlayers = ["nolayer"]\n')
    r = subsume("check", "explore", "--deployment", str(bad))
    assert r.returncode == 2 and f"{bad}: hosts.off.layers[0]" in r.stderr
    r = subsume("up", "explore", "--deployment", str(TWO), "--host", "moon")
    assert r.returncode == 2 and "no host 'moon'" in r.stderr and "robot, offboard" in r.stderr
    r = subsume("up", "explore", "--deployment", str(TWO))
    assert r.returncode == 2 and "--host robot | --host offboard" in r.stderr
    r = subsume("check", "explore", "--deployment", str(TWO))
    assert r.returncode == 0 and "hosts offboard, robot" in r.stdout


def test_host_in_a_wiring_file_is_refused_with_where_it_belongs(tmp_path: Path) -> None:
    f = tmp_path / "w.toml"
    f.write_text('layer = "w"\nextends = "level0"\n[modules.extra]\nnode = "wander"\nhost = "offboard"\n')
    with pytest.raises(ConfigError) as e:
        wiring.load(str(f))
    assert f"{f}: modules.extra.host: " in str(e.value) and "deployment manifest" in str(e.value)
