"""Wiring files: the shipped systems load; every kind of mistake is a ConfigError naming file and entry."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from subsume import wiring
from subsume.errors import ConfigError

SYSTEMS = ["level0", "wander", "explore", "wall", "doors"]


@pytest.mark.parametrize("name", SYSTEMS)
def test_shipped_systems_load(name: str) -> None:
    s = wiring.load(name)
    assert s.layers[0] == "level0"
    assert {"feelforce", "runaway", "collide", "turn", "forward"} <= set(s.modules)


def test_both_robots_stand_on_the_identical_level0() -> None:
    wander, wall = wiring.load("explore"), wiring.load("doors")
    l0 = [m for m, spec in wander.modules.items() if spec.layer == "level0"]
    assert l0 == [m for m, spec in wall.modules.items() if spec.layer == "level0"]
    for m in l0:
        a, b = wander.modules[m], wall.modules[m]
        assert (a.file, a.cls, a.params) == (b.file, b.cls, b.params)
    assert wander.files[0] == wall.files[0] == str((wiring.SYSTEMS_DIR / "level0.toml").resolve())
    # every level-0 wire is the same in both: higher layers only add or mediate
    for sink, inp in wiring.load("level0").inputs.items():
        assert wander.inputs[sink].original == wall.inputs[sink].original == inp.original


def test_routes_bypass_the_mediator_unless_mediated() -> None:
    s = wiring.load("wander")
    assert s.route("feelforce.sonar") == "subsume/robot/out/robot/sonar"
    assert s.route("turn.heading") == "subsume/robot/in/turn/heading"
    assert [i.sink for i in s.mediated_inputs("robot")] == ["turn.heading"]
    assert s.mediated_inputs("offboard") == []


def write(tmp: Path, name: str, text: str) -> Path:
    p = tmp / f"{name}.toml"
    p.write_text(text)
    return p


BASE = """
layer = "base"
[modules.feelforce]
[modules.runaway]
[modules.turn]
[[wire]]
from = "robot.sonar"
to = "feelforce.sonar"
[[wire]]
from = "feelforce.force"
to = "runaway.force"
[[wire]]
from = "runaway.heading"
to = "turn.heading"
"""

CASES = {
    "unknown module": ('[[wire]]\nfrom = "nobody.force"\nto = "runaway.force"', "wire[0].from", "not defined"),
    "unknown port": ('[[wire]]\nfrom = "feelforce.farce"\nto = "runaway.force"', "wire[0].from", "no output 'farce'"),
    "type mismatch": ('[[wire]]\nfrom = "robot.sonar"\nto = "runaway.force"', "wire[0].to[0]", "sends sonar"),
    "fed twice": (
        '[[wire]]\nfrom = "robot.odometry"\nto = "turn.odometry"\n'
        '[[wire]]\nfrom = "feelforce.force"\nto = "runaway.force"',
        "wire[1].to[0]",
        "already fed",
    ),
    "duplicate module": ("[modules.turn]", "modules.turn", "already defined"),
    "zero T": (
        '[modules.avoid]\n[[suppress]]\nat = "turn.heading"\nby = "avoid.heading"\nT = 0',
        "suppress[0].T",
        "> 0",
    ),
    "negative T": (
        '[modules.avoid]\n[[suppress]]\nat = "turn.heading"\nby = "avoid.heading"\nT = -1.0',
        "suppress[0].T",
        "> 0",
    ),
    "unknown node": ("[modules.ghost]", "modules.ghost.node", "no node 'ghost'"),
    "bad param": ("[modules.wander]\nparams = { perod = 3 }", "modules.wander.params", "no parameter 'perod'"),
    "bad param type": ('[modules.wander]\nparams = { period = "soon" }', "modules.wander.params", "not a valid float"),
    "unknown key": ("wires = []", "wires", "unknown key"),
    "bad layer priority": ('priority = "urgent"', "priority", "expected one of normal, realtime"),
    "bad module priority": ("[modules.wander]\npriority = 1", "modules.wander.priority", "expected one of normal"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_check_errors_name_file_and_entry(tmp_path: Path, case: str) -> None:
    extra, entry, words = CASES[case]
    write(tmp_path, "base", BASE)
    top = write(tmp_path, "top", f'layer = "top"\nextends = "base"\n{extra}\n')
    with pytest.raises(ConfigError) as err:
        wiring.load(str(top))
    assert str(top) in str(err.value) and entry in str(err.value) and words in str(err.value), str(err.value)


def test_missing_extends_and_cycles(tmp_path: Path) -> None:
    top = write(tmp_path, "top", 'extends = "nowhere"\n')
    with pytest.raises(ConfigError, match="cannot find the layer 'nowhere'"):
        wiring.load(str(top))
    write(tmp_path, "a", 'extends = "b"\n')
    write(tmp_path, "b", 'extends = "a"\n')
    with pytest.raises(ConfigError, match="extends forms a cycle"):
        wiring.load(str(tmp_path / "a.toml"))


def test_suppression_cycle_detected(tmp_path: Path) -> None:
    # two modules each suppressing a wire into the other
    p = write(
        tmp_path,
        "loop",
        """
[modules.a]
node = "avoid"
[modules.b]
node = "avoid"
[modules.w]
node = "wall"
[[wire]]
from = "w.attract"
to = ["a.attract", "b.attract"]
[[suppress]]
at = "a.force"
by = "w.attract"
T = 1.0
[[suppress]]
at = "b.force"
by = "w.attract"
T = 1.0
""",
    )
    wiring.load(str(p))  # w suppresses both: no cycle
    p2 = write(
        tmp_path,
        "loop2",
        """
[modules.a]
node = "integrate"
[modules.b]
node = "integrate"
[modules.c]
node = "door"
[[wire]]
from = "c.door"
to = ["a.init", "b.init"]
[[suppress]]
at = "a.init"
by = "b.integral"
T = 1.0
[[suppress]]
at = "b.init"
by = "a.integral"
T = 1.0
""",
    )
    with pytest.raises(ConfigError, match="suppression cycle"):
        wiring.load(str(p2))


def test_cli_check_exits_2_and_starts_nothing(tmp_path: Path) -> None:
    write(tmp_path, "base", BASE)
    top = write(tmp_path, "top", 'extends = "base"\n[modules.turn]\n')
    r = subprocess.run([sys.executable, "-m", "subsume", "check", str(top)], capture_output=True, text=True)
    assert r.returncode == 2
    assert str(top) in r.stderr and "modules.turn" in r.stderr
    ok = subprocess.run([sys.executable, "-m", "subsume", "check", "explore"], capture_output=True, text=True)
    assert ok.returncode == 0 and "explore: OK" in ok.stdout
    unknown = subprocess.run([sys.executable, "-m", "subsume", "check", "nonesuch"], capture_output=True, text=True)
    assert unknown.returncode == 2 and "known systems" in unknown.stderr


def test_graph_draws_s_and_i_nodes(tmp_path: Path) -> None:
    from subsume.graph import svg

    out = svg(wiring.load("explore"))
    assert out.startswith("<svg") and out.count(">S<") == 2 and out.count(">I<") == 1
    for m in ("feelforce", "pathplan", "whenlook"):
        assert f">{m}<" in out


def test_level0_asks_for_realtime_and_a_module_may_say_otherwise(tmp_path: Path) -> None:
    s = wiring.load("explore")
    rt = {m for m, spec in s.modules.items() if spec.priority == "realtime"}
    assert rt == {"feelforce", "runaway", "collide", "turn", "forward"}
    write(
        tmp_path,
        "base",
        'priority = "realtime"\n' + BASE.replace("[modules.turn]", '[modules.turn]\npriority = "normal"'),
    )
    top = write(tmp_path, "top", 'layer = "top"\nextends = "base"\n[modules.wander]\n')
    mods = wiring.load(str(top)).modules
    assert (mods["feelforce"].priority, mods["turn"].priority, mods["wander"].priority) == (
        "realtime",
        "normal",
        "normal",
    )
