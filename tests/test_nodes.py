"""Behaviour modules as pure state machines: scripted inputs in, outputs asserted step by step."""

from __future__ import annotations

import math
import random
from collections.abc import Callable

import pytest

from subsume.bus.messages import (
    Busy,
    Distance,
    Force,
    Goal,
    Halt,
    Header,
    Heading,
    Message,
    Motion,
    Odometry,
    Signal,
    Sonar,
)
from subsume.errors import ConfigError, PortError
from subsume.nodes import load_node
from subsume.nodes.module import NIL, Module, Ports, way_clear, wrap_angle

A0 = math.radians(15)


class Script:
    """Feeds a module one step at a time, as the runner would."""

    def __init__(self, module: Module) -> None:
        self.m = module
        self.ports = Ports(type(module).inputs)
        self.seq = 0

    def step(self, now: float, **inputs: Message) -> dict[str, Message]:
        for port, msg in inputs.items():
            self.ports.put(port, msg, Header("test", self.seq, now), now)
            self.seq += 1
        self.ports.begin_step(set(inputs))
        return self.m.step(self.ports, now)


def ring(default: float = 6.0, **at: float) -> Sonar:
    r = [default] * 12
    for k, v in at.items():
        r[int(k[1:])] = v
    return Sonar(tuple(r), 6.0, A0)


def odo(x: float = 0, y: float = 0, th: float = 0, s: float = 0) -> Odometry:
    return Odometry(x, y, th, s, 0, 0)


def test_feelforce_pushes_away_with_inverse_square() -> None:
    s = Script(load_node("feelforce")(gain=1.0))
    f = s.step(0, sonar=ring(s0=0.5, s11=0.5))["force"]  # obstacle straight ahead (±15°)
    assert isinstance(f, Force)
    assert f.x == pytest.approx(-2 * 4 * math.cos(A0)) and f.y == pytest.approx(0, abs=1e-9)
    f2 = s.step(1, sonar=ring(s0=1.0, s11=1.0))["force"]
    assert isinstance(f2, Force) and f2.x == pytest.approx(f.x / 4)
    assert s.step(2, sonar=ring())["force"] == Force(0.0, 0.0)  # no echoes: no force


def test_runaway_flees_only_when_the_force_is_too_large() -> None:
    s = Script(load_node("runaway")(threshold=1.0, distance=0.7))
    assert s.step(0, force=Force(0.5, 0.5)) == {}
    out = s.step(1, force=Force(0.0, -2.0))["heading"]
    assert isinstance(out, Heading) and out.angle == pytest.approx(-math.pi / 2) and out.distance == 0.7
    assert s.m.state == "fleeing"


def test_runaway_caught_between_a_wall_ahead_and_something_behind_runs_the_nearest_clear_way() -> None:
    s = Script(load_node("runaway")(threshold=1.0, clearance=0.6, widest=120.0))
    s.step(0, sonar=ring())
    assert s.step(0.1, force=Force(2.0, 0.0))["heading"].angle == pytest.approx(0.0)  # type: ignore[attr-defined]
    # a wall 0.3 m ahead (the pair COLLIDE watches) and to the left front: the way ahead would be halted
    s.step(0.2, sonar=ring(s0=0.3, s11=0.3, s1=0.4))
    out = s.step(0.3, force=Force(2.0, 0.1))["heading"]
    assert isinstance(out, Heading) and out.angle == pytest.approx(math.radians(-60))  # right, out of the line
    # boxed in on every side within the widest turn: along the force after all (nothing better)
    s.step(0.4, sonar=ring(default=0.3))
    assert s.step(0.5, force=Force(2.0, 0.0))["heading"].angle == pytest.approx(0.0)  # type: ignore[attr-defined]


def test_runaway_turned_across_a_nook_heads_for_the_one_sonar_that_sees_out() -> None:
    """No pair is clear, so no way is by COLLIDE's measure; but the mouth shows in one sonar (255°,
    75° off the force behind): along the force the robot would stand halted for good. Boxed in all
    round, it waits a second (``patience``) for a way to open, as one would among things on the move;
    then it takes the mouth."""

    def flee(frames: int, nook: Sonar, opened: range = range(0)) -> float:
        s = Script(load_node("runaway")(threshold=1.0, clearance=0.6, widest=120.0, patience=1.0))
        for k in range(frames):
            sonar = ring() if k in opened else nook
            out = s.step(k * 0.05, sonar=sonar, force=Force(-7.0, 0.0))["heading"]
        assert isinstance(out, Heading)
        return wrap_angle(out.angle)

    nook = ring(default=0.2, s2=0.4, s3=0.4, s8=1.3)
    assert flee(10, nook) == pytest.approx(math.pi), "along the force while it waits"
    assert flee(22, nook) == pytest.approx(math.radians(-105)), "then out of the mouth"
    assert flee(22, nook, opened=range(10, 11)) == pytest.approx(math.radians(-105)), "a way shown for a frame is none"
    assert flee(30, nook, opened=range(4, 16)) == pytest.approx(math.pi), (
        "one open half a second: the wait begins again"
    )
    # the one long return is over the widest turn off the force: along the force, as before
    assert flee(40, ring(default=0.2, s1=1.3)) == pytest.approx(math.pi)


def test_a_way_is_judged_by_the_pair_of_sonars_either_side_of_it() -> None:
    """The pair COLLIDE would watch facing that way: for 179° the sonars at 165° and 195°, not 135°."""
    assert way_clear(ring(s4=0.3), math.radians(179), 0.6)  # 135°: not in the way
    assert not way_clear(ring(s6=0.3), math.radians(179), 0.6)  # 195°: in it
    assert not way_clear(ring(s4=0.3), math.radians(164), 0.6) and way_clear(ring(s4=0.3), math.radians(166), 0.6)
    assert way_clear(ring(s5=0.3), math.radians(-179), 0.6) is False  # the same way, the other side of ±180°
    assert not way_clear(Sonar((), 6.0, A0), 0.0, 0.6), "a malformed frame with no sonars: no way is clear"


def test_collide_halts_while_something_is_in_front_then_releases() -> None:
    """It says both ends' judgement on every frame: its silence is a fault FORWARD can see."""
    s = Script(load_node("collide")(distance=0.4))
    clear = Halt(False)
    assert s.step(0, sonar=ring(s1=0.1)) == {"halt": clear, "back": clear}  # 45° is not in the path
    assert s.step(1, sonar=ring(s11=0.3)) == {"halt": Halt(True), "back": clear}
    assert s.step(2, sonar=ring(s0=0.2)) == {"halt": Halt(True), "back": clear}
    assert s.m.state == "halting"
    assert s.step(3, sonar=ring()) == {"halt": clear, "back": clear}
    assert s.m.state == NIL


def test_turn_rotates_then_hands_over_to_forward_then_idles() -> None:
    """The paper's TURN (a robot that must not back up): turn first, then go."""
    s = Script(load_node("turn")(reverse=False, tolerance=0.3))
    assert s.step(0, odometry=odo()) == {}
    out = s.step(0.05, heading=Heading(math.pi / 2, 1.0))
    assert out["busy"] == Busy(True) and out["turn"].w > 0  # type: ignore[attr-defined]
    out = s.step(0.5, odometry=odo(th=math.pi / 2 - 0.01))
    assert out["forward"] == Distance(1.0) and s.m.state == "holding"
    out = s.step(0.6, odometry=odo(th=math.pi / 2))
    assert "turn" in out and "forward" not in out
    out = s.step(3.0, forward_busy=Busy(False))
    assert s.m.state == NIL and out["busy"] == Busy(False) and out["turn"].w == 0  # type: ignore[attr-defined]


def test_turn_keeps_driving_on_small_changes_and_turns_again_on_large() -> None:
    s = Script(load_node("turn")(reverse=False, tolerance=0.3))
    s.step(0, odometry=odo())
    s.step(0.1, heading=Heading(0.0, 1.0))
    assert s.m.state == "holding"
    out = s.step(0.2, heading=Heading(0.2, 1.0))
    assert out == {"forward": Distance(1.0)} and s.m.state == "holding"  # steering follows odometry
    out = s.step(0.3, heading=Heading(2.0, 1.0))
    assert out["forward"] == Distance(0.0) and s.m.state == "turning"


def test_turn_never_stands_still_to_turn_when_it_may_back_up() -> None:
    """Tail first, every heading is within a quarter turn of one end: TURN hands over at once and
    steers the rest on the move, even abeam, and a heading that flips ends reverses without a stop."""
    s = Script(load_node("turn")())
    s.step(0, odometry=odo())
    out = s.step(0.05, heading=Heading(math.pi / 2, 1.0))  # abeam
    assert out["forward"] == Distance(1.0) and s.m.state == "holding" and out["turn"].w > 0  # type: ignore[attr-defined]
    out = s.step(0.1, heading=Heading(-2.5, 1.0))  # now behind, on the other side
    assert out["forward"] == Distance(-1.0) and s.m.state == "holding"


def test_turn_refused_by_a_halted_end_turns_on_towards_the_heading_offering_the_leg_again() -> None:
    """Boxed in fore and aft, the way out abeam: handed over nose first, FORWARD refuses (COLLIDE halts
    the nose). Steering on the move turns nothing that cannot move: TURN keeps turning the nose towards
    the heading and offers FORWARD the leg again as it turns, so the robot goes the moment the nose is
    clear; refused when facing the heading, that way is shut and TURN is done."""
    s = Script(load_node("turn")())
    s.step(0, odometry=odo())
    out = s.step(0.05, heading=Heading(1.5, 0.5))
    assert out["forward"] == Distance(0.5) and s.m.state == "holding"
    s.step(0.15, forward_busy=Busy(False))  # refused
    assert s.m.state == "holding"
    out = s.step(0.2, odometry=odo(th=0.5))
    assert out["turn"].w > 0 and out["forward"] == Distance(0.5)  # type: ignore[attr-defined]  # offered again
    s.step(0.25, forward_busy=Busy(False))  # refused again: still turning
    out = s.step(0.3, odometry=odo(th=0.9))
    assert out["turn"].w > 0 and "forward" not in out  # type: ignore[attr-defined]  # not offered every frame
    out = s.step(0.35, odometry=odo(th=1.0))
    assert out["forward"] == Distance(0.5)
    s.step(0.4, forward_busy=Busy(True))  # the nose came clear: it drives
    out = s.step(0.6, odometry=odo(th=1.1, s=0.1), forward_busy=Busy(False))  # halted 0.1 m into 0.5 m
    assert s.m.state == "holding" and out["turn"].w > 0  # type: ignore[attr-defined]
    s.step(0.8, odometry=odo(th=1.4, s=0.1))
    out = s.step(0.9, forward_busy=Busy(False))  # facing the heading, and refused
    assert s.m.state == NIL and out["busy"] == Busy(False)
    # halted after most of its leg is a leg done, whatever the error: no turn in place
    s.step(1.0, heading=Heading(1.0, 0.5))
    s.step(1.05, forward_busy=Busy(True))
    s.step(2.0, odometry=odo(th=1.4, s=0.4), forward_busy=Busy(False))
    assert s.m.state == NIL


def test_forward_travels_the_distance_and_a_halt_stops_it() -> None:
    s = Script(load_node("forward")(v_max=0.3))
    s.step(0, odometry=odo(s=10.0))
    out = s.step(0.1, distance=Distance(1.0))
    assert out["busy"] == Busy(True) and out["forward"].v == pytest.approx(0.3)  # type: ignore[attr-defined]
    out = s.step(0.2, odometry=odo(s=10.95))
    assert out["forward"].v == pytest.approx(0.05)  # type: ignore[attr-defined]
    out = s.step(0.3, odometry=odo(s=11.0))
    assert out == {"forward": out["forward"], "busy": Busy(False)} and out["forward"].v == 0  # type: ignore[attr-defined]
    s.step(0.4, distance=Distance(1.0))
    out = s.step(0.45, halt=Halt(True))
    assert out["busy"] == Busy(False) and out["forward"].v == 0  # type: ignore[attr-defined]
    assert s.step(0.5, distance=Distance(1.0)) == {"busy": Busy(False)}  # refused while the halt is present
    s.step(0.9, halt=Halt(False))  # clear
    out = s.step(1.0, distance=Distance(1.0))
    assert out["busy"] == Busy(True)


def test_forward_takes_collides_silence_for_a_halt_until_it_speaks_again() -> None:
    """A COLLIDE killed or frozen guards nothing: once it has spoken for an end, ``guard`` seconds
    without a word stop the motion that way (not the other: backing away is still let); an end
    nothing ever spoke for is not held."""
    s = Script(load_node("forward")(v_max=0.3, guard=0.5))
    s.step(0, odometry=odo(s=0.0), halt=Halt(False), back=Halt(False))
    assert s.step(0.05, distance=Distance(2.0))["busy"] == Busy(True)
    assert s.step(0.1, halt=Halt(False)) == {}  # a word from COLLIDE is not a new motor command
    assert s.step(0.5, odometry=odo(s=0.1))["forward"].v == pytest.approx(0.3)  # type: ignore[attr-defined]
    out = s.step(0.65, odometry=odo(s=0.15))  # 0.55 s since COLLIDE's last word
    assert out["forward"].v == 0 and out["busy"] == Busy(False) and s.m.state == NIL  # type: ignore[attr-defined]
    assert s.step(0.7, distance=Distance(1.0)) == {"busy": Busy(False)}  # refused while it is silent
    assert s.step(0.75, back=Halt(False)) == {}
    assert s.step(0.8, distance=Distance(-1.0))["busy"] == Busy(True)  # the rear is guarded: back away
    s.step(0.85, back=Halt(False), halt=Halt(False))  # it speaks again
    out = s.step(0.9, distance=Distance(1.0))
    assert s.m.state == "driving" and out["forward"].v == pytest.approx(0.3)  # type: ignore[attr-defined]
    unguarded = Script(load_node("forward")(v_max=0.3))
    unguarded.step(0, odometry=odo(s=0.0))
    assert unguarded.step(5.0, distance=Distance(1.0))["busy"] == Busy(True)


def test_avoid_holds_an_attraction_gone_silent_for_its_leg_perturbing_it_afresh() -> None:
    """WANDER speaks every 10 s: AVOID holds its heading in the odometry frame for the leg and
    perturbs it afresh as the force changes ("to avoid any obvious obstacles" all the way), shorter
    by what the robot has travelled; a robot that cannot go is let be after ``hold``, idle."""
    s = Script(load_node("avoid")())
    s.step(0.0, odometry=odo(), force=Force(0.0, 0.0))
    out = s.step(0.05, attract=Force(2.0, 0.0))
    assert out["heading"] == Heading(0.0, 2.0)
    assert s.step(0.3, force=Force(0.0, 0.0)) == {}  # not every frame
    # turned 0.5 rad, drove 0.5 m; a wall on the left pushes right
    out = s.step(0.6, odometry=odo(th=0.5, s=0.5), force=Force(0.0, -0.3))
    h = out["heading"]
    assert h.distance == pytest.approx(1.5)  # type: ignore[attr-defined]
    assert h.angle == pytest.approx(math.atan2(1.5 * math.sin(-0.5) - 0.3, 1.5 * math.cos(-0.5)))  # type: ignore[attr-defined]
    assert s.step(1.2, odometry=odo(th=0.5, s=1.95), force=Force(0.0, 0.0)) == {}  # the leg is travelled
    stuck = Script(load_node("avoid")())
    stuck.step(0.0, odometry=odo(), force=Force(0.0, 0.0))
    stuck.step(0.05, attract=Force(2.0, 0.0))
    assert "heading" in stuck.step(2.9, force=Force(0.0, 0.1))
    assert stuck.step(3.5, force=Force(0.0, 0.1)) == {}  # held no longer than ``hold``
    # with no odometry wired (the wall-hugger's AVOID: WALL speaks every frame) nothing is held
    plain = Script(load_node("avoid")())
    plain.step(0.05, attract=Force(2.0, 0.0), force=Force(0.0, 0.0))
    assert plain.step(0.6, force=Force(0.0, -0.3)) == {}


def test_avoid_adds_repulsion_to_the_attraction() -> None:
    s = Script(load_node("avoid")(distance=2.0))
    assert s.step(0, force=Force(-1.0, 0.0)) == {}  # no attraction yet: AVOID is quiet
    out = s.step(0.1, attract=Force(1.0, 1.0))["heading"]
    assert isinstance(out, Heading) and out.angle == pytest.approx(math.pi / 2)
    assert out.distance == pytest.approx(math.sqrt(2))


def wall_on_the_right(d: float, ahead: float | None = None) -> Sonar:
    """A straight wall ``d`` from the robot's surface on its right (and one ``ahead`` across its path)."""
    r = []
    for i in range(12):
        a = A0 + i * math.pi / 6
        hits = [d / -math.sin(a)] if math.sin(a) < 0 else []
        if ahead is not None and math.cos(a) > 0:
            hits.append(ahead / math.cos(a))
        r.append(min([6.0, *hits]))
    return Sonar(tuple(r), 6.0, A0)


def bearing(f: Message) -> float:
    assert isinstance(f, Force)
    return math.degrees(math.atan2(f.y, f.x))


def test_wall_runs_along_the_nearest_echo_bent_towards_it_when_far_and_away_when_near() -> None:
    s = Script(load_node("wall")(distance=0.4, gain=3.0, bend=60.0))
    assert s.step(0, sonar=wall_on_the_right(0.4)) == {}  # no odometry yet
    assert bearing(s.step(0.1, sonar=wall_on_the_right(0.4), odometry=odo())["attract"]) == pytest.approx(0, abs=5)
    assert s.m.state == "following"
    assert -60 < bearing(s.step(0.2, sonar=wall_on_the_right(0.6))["attract"]) < -20  # too far: in towards it
    assert 20 < bearing(s.step(0.3, sonar=wall_on_the_right(0.25))["attract"]) < 60  # too near: out
    # a wall across the path nearer than the one beside: a concave corner, turn away from it (left)
    assert bearing(s.step(0.4, sonar=wall_on_the_right(0.4, ahead=0.3))["attract"]) > 60
    left = Script(load_node("wall")(side="left", distance=0.4))
    left.step(0, odometry=odo())
    mirrored = Sonar(tuple(reversed(wall_on_the_right(0.6).ranges)), 6.0, A0)
    assert 20 < bearing(left.step(0.1, sonar=mirrored)["attract"]) < 60  # the mirror image: in towards it, left


def test_wall_goes_straight_on_with_no_wall_in_reach_and_leaves_an_island_it_has_lapped() -> None:
    s = Script(load_node("wall")(reach=1.0, lap=330.0, leave=5.0))
    s.step(0, odometry=odo(th=0.3), sonar=ring())
    assert s.m.state == "searching"
    # the heading is held in the world: as the robot turns, the vector turns back
    assert bearing(s.step(0.1, odometry=odo(th=0.8), sonar=ring())["attract"]) == pytest.approx(-math.degrees(0.5))
    # following an island on the right, the robot turns right, a full lap: it leaves, away from it
    t, th = 0.2, 0.8
    while s.m.state != "leaving" and t < 20:
        th -= 0.1
        out = s.step(t, odometry=odo(th=th), sonar=wall_on_the_right(0.3))
        t += 0.1
    assert s.m.state == "leaving" and math.degrees(0.8 - th) == pytest.approx(330, abs=10)
    assert bearing(out["attract"]) == pytest.approx(90, abs=5)
    s.step(t + 1.0, odometry=odo(th=th), sonar=wall_on_the_right(0.3))
    assert s.m.state == "leaving"  # for ``leave`` seconds, whatever it feels
    s.step(t + 6.0, odometry=odo(th=th), sonar=wall_on_the_right(0.3))
    assert s.m.state == "following"
    # inside a room the turns are the other way: laps there are no island
    r = Script(load_node("wall")())
    for k in range(100):
        r.step(k * 0.1, odometry=odo(th=k * 0.1), sonar=wall_on_the_right(0.3))
    assert r.m.state == "following"


def test_integrate_keeps_the_goal_current_as_the_robot_moves() -> None:
    s = Script(load_node("integrate")())
    assert s.step(0, motion=Motion(1.0, 0.0, 0.0)) == {}  # not initialised: silent
    g = s.step(1, init=Goal(0.0, 3.0))["integral"]
    assert g == Goal(0.0, 3.0)
    g = s.step(2, motion=Motion(1.0, 0.0, math.pi / 2))["integral"]  # drove 1 m, turned left 90°
    assert isinstance(g, Goal) and g.distance == pytest.approx(2.0) and g.angle == pytest.approx(-math.pi / 2)
    s.m.reset()
    assert s.step(3, motion=Motion(1.0, 0.0, 0.0)) == {}


def test_door_sees_a_long_return_flanked_by_short_ones_abeam_only() -> None:
    s = Script(load_node("door")())
    out = s.step(0, sonar=ring(3.0, s8=6.0, s7=1.0, s9=1.1))["door"]  # sonar 8 looks at -105°
    assert isinstance(out, Goal) and math.degrees(out.angle) == pytest.approx(-105.0)
    assert s.step(1, sonar=ring(3.0, s1=6.0, s0=1.0, s2=1.0)) == {}  # 45°: along a corridor, not a door
    assert s.step(2, sonar=ring(3.0, s8=6.0, s7=2.5, s9=2.5)) == {}  # too far: the jambs fill the beam


def test_door_does_not_report_a_door_just_gone_through() -> None:
    """Told the robot reached the door it sought, DOOR keeps where it was (odometry frame): seen again
    from elsewhere it is not reported until ``forget`` has passed; another door is."""
    s = Script(load_node("door")(forget=100.0, same=1.0))
    door = ring(3.0, s8=6.0, s7=1.0, s9=1.1)  # abeam right (-105°), 1.05 m off
    assert "door" in s.step(0, odometry=odo(), sonar=door)
    s.step(5, odometry=odo(x=0.3, y=-1.5), passed=Signal(1.0))  # SEEK reached it
    # out again, and seen from the other side of the doorway: the same place
    assert s.step(30, odometry=odo(x=-0.27, y=-2.06, th=math.radians(195)), sonar=door) == {}
    assert s.m.state == "gone-through"
    assert "door" in s.step(40, odometry=odo(x=4.0), sonar=door)  # another door, 4 m on
    assert "door" in s.step(106, odometry=odo(), sonar=door)  # forgotten: a door again


def test_whenlook_looks_once_per_idle_spell() -> None:
    s = Script(load_node("whenlook")(idle=2.0, patience=1.0))
    assert s.step(0, busy=Busy(False)) == {}
    out = s.step(2.0, busy=Busy(False))
    assert "look" in out and "inhibit" in out
    assert s.step(3.5, busy=Busy(False)) == {}  # patience ran out: WANDER goes free
    assert s.step(9.0, busy=Busy(False)) == {}  # no second look while still idle
    s.step(9.5, busy=Busy(True))
    assert "look" in s.step(12.0, busy=Busy(False)) or "look" in s.step(14.1, busy=Busy(False))


def test_reset_returns_to_nil() -> None:
    m = load_node("pathplan")()
    s = Script(m)
    s.step(0, integral=Goal(0.5, 5.0))
    assert m.state == "pursuing"
    m.reset()
    assert m.state == NIL


def test_undeclared_ports_and_params_fail_loudly() -> None:
    m = load_node("runaway")()
    p = Ports(type(m).inputs)
    with pytest.raises(PortError):
        p.get("odometry", Odometry)
    with pytest.raises(ConfigError, match="no parameter 'gain'"):
        load_node("runaway")(gain=3)
    with pytest.raises(ConfigError, match="no node"):
        load_node("nonesuch")
    with pytest.raises(ConfigError, match="neither 'right' nor 'left'"):
        load_node("wall")(side="rght")


def test_wrap_angle() -> None:
    for a in (-7.0, -math.pi, 0.0, 3.0, math.pi, 10.0):
        w = wrap_angle(a)
        assert -math.pi < w <= math.pi and math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)


def test_a_command_before_the_first_odometry_is_not_lost() -> None:
    s = Script(load_node("turn")())
    assert s.step(0, heading=Heading(1.0, 1.0)) == {}  # nothing to turn against yet
    out = s.step(0.05, odometry=odo())
    assert s.m.state == "holding" and out["turn"].w > 0 and out["forward"] == Distance(1.0)  # type: ignore[attr-defined]
    f = Script(load_node("forward")())
    assert f.step(0, distance=Distance(1.0)) == {}
    assert f.step(0.05, odometry=odo())["busy"] == Busy(True)


def test_turn_takes_a_heading_behind_tail_first_and_goes_at_once() -> None:
    """A round robot with sonars all round need not turn round to flee: it backs away."""
    s = Script(load_node("turn")())
    s.step(0, odometry=odo())
    out = s.step(0.05, heading=Heading(3.0, 0.5))  # almost straight behind
    assert out["forward"] == Distance(-0.5) and s.m.state == "holding"
    assert abs(out["turn"].w) < 0.5  # type: ignore[attr-defined]  # a small correction, on the move
    s2 = Script(load_node("turn")(reverse=False))
    s2.step(0, odometry=odo())
    out = s2.step(0.05, heading=Heading(3.0, 0.5))
    assert "forward" not in out and s2.m.state == "turning"  # the paper's way: turn round first


def test_turn_takes_a_heading_flipped_to_the_other_side_tail_first_instead_of_turning_round() -> None:
    """A way out on each side (the two ends of one line, as between two things fore and aft): a heading
    that flips from one to the other reverses the drive; it does not turn the robot round in place.
    Near abeam either end will do, and the one that keeps the target is taken."""
    s = Script(load_node("turn")())
    s.step(0, odometry=odo())
    out = s.step(0.05, heading=Heading(1.5, 0.5))  # out to the left, nose first
    assert out["forward"] == Distance(0.5)
    out = s.step(0.1, heading=Heading(-1.6, 0.5))  # now out to the right
    assert out["forward"] == Distance(-0.5) and s.m.state == "holding"
    assert abs(wrap_angle(s.m.target - 1.5)) < 0.1  # the same line: nothing to turn
    out = s.step(0.15, heading=Heading(1.45, 0.5))  # and back to the left
    assert out["forward"] == Distance(0.5) and abs(wrap_angle(s.m.target - 1.45)) < 1e-9


def test_turn_never_commands_a_turn_faster_than_its_limit_even_as_it_hands_over() -> None:
    """Handed over with the heading almost abeam, the error is near a quarter turn: the steering
    correction must be within the base's top rate (``w_hand``: the base would clamp it, and count it),
    and then within ``w_max``."""
    s = Script(load_node("turn")())
    s.step(0, odometry=odo())
    out = s.step(0.05, heading=Heading(1.5, 1.0))  # just short of abeam: nose first, 1.5 rad to go
    assert s.m.state == "holding" and out["forward"] == Distance(1.0)
    assert 0 < out["turn"].w <= s.m.p.w_hand  # type: ignore[attr-defined]
    assert 0 < s.step(0.1, odometry=odo())["turn"].w <= s.m.p.w_max  # type: ignore[attr-defined]


def test_forward_reverses_a_negative_distance_and_only_the_rear_halt_stops_that() -> None:
    s = Script(load_node("forward")(v_max=0.3))
    s.step(0, odometry=odo(s=0.0))
    out = s.step(0.1, distance=Distance(-1.0))
    assert out["forward"].v == pytest.approx(-0.3) and s.m.state == "reversing"  # type: ignore[attr-defined]
    out = s.step(0.15, halt=Halt(True))  # something in front: no matter, it is backing away
    assert "forward" not in out and s.m.state == "reversing"
    out = s.step(0.2, back=Halt(True))  # something behind: stop
    assert out["forward"].v == 0 and out["busy"] == Busy(False)  # type: ignore[attr-defined]


def test_collide_watches_the_rear_pair_on_back() -> None:
    s = Script(load_node("collide")(distance=0.4))
    assert s.step(0, sonar=ring(s5=0.3)) == {"back": Halt(True), "halt": Halt(False)}  # 165°: just off the tail
    assert s.step(1, sonar=ring(s6=0.3, s0=0.2)) == {"back": Halt(True), "halt": Halt(True)}
    assert s.step(2, sonar=ring()) == {"back": Halt(False), "halt": Halt(False)}


def test_avoid_lets_the_goal_yield_when_something_is_too_close() -> None:
    s = Script(load_node("avoid")(danger=1.0, flee=0.4))
    out = s.step(0, force=Force(-0.3, 0.0), attract=Force(2.0, 0.0))["heading"]
    assert isinstance(out, Heading) and out.angle == pytest.approx(0.0)  # perturbed, still ahead
    out = s.step(0.1, force=Force(-1.5, 0.5), attract=Force(2.0, 0.0))["heading"]
    assert isinstance(out, Heading) and out.angle == pytest.approx(math.atan2(0.5, -1.5)) and out.distance == 0.4


def test_avoid_in_control_flees_on_the_force_without_waiting_for_the_goal() -> None:
    s = Script(load_node("avoid")(danger=1.0, stale=1.0))
    assert "heading" in s.step(0, force=Force(-0.1, 0.0), attract=Force(1.0, 0.0))
    out = s.step(0.2, force=Force(0.0, 1.5))  # a new force only: RUNAWAY is silenced, AVOID flees now
    assert isinstance(out["heading"], Heading) and out["heading"].angle == pytest.approx(math.pi / 2)
    assert s.step(0.3, force=Force(0.0, 0.5)) == {}  # a harmless force waits for the goal
    assert s.step(1.5, force=Force(0.0, 1.5)) == {}  # the goal is stale: AVOID is not in control, RUNAWAY is


def test_avoid_lets_still_walls_beside_an_open_way_steer_it_not_send_it_back() -> None:
    """At a corridor's mouth the walls either side sum to a force past RUNAWAY's threshold, pointing out
    of it: fled, the robot never went in. Still things beside a way that is open only steer it, as
    much of their force as leaves the heading open; what is coming, or every way shut, is fled as
    before; and without FEELFORCE's word on what is coming, AVOID cannot tell, and flees."""
    walls = ring(s2=0.45, s3=0.45, s8=0.45, s9=0.45, s1=0.6, s10=0.6, s0=1.0, s11=1.0)
    force, goal, nothing = Force(-1.2, -0.4), Force(2.0, 0.0), Force(0.0, 0.0)

    def heading(**inputs: Message) -> Heading:
        s = Script(load_node("avoid")(danger=1.2, open=0.5))
        out = s.step(0, force=force, attract=goal, **inputs)["heading"]
        assert isinstance(out, Heading)
        return out

    steered = heading(coming=nothing, sonar=walls)
    assert steered.angle == pytest.approx(math.atan2(-0.4, 0.8)) and steered.distance == 2.0  # on, a little aside
    fled = heading(coming=Force(-0.3, 0.0), sonar=walls)
    assert fled.distance == 0.5 and abs(fled.angle) > math.pi / 2, "something coming is fled"
    assert heading(sonar=walls).distance == 0.5, "without FEELFORCE's word, the whole force is danger"
    # the way the whole force would steer it is shut (a jamb 0.4 m off, 45° right): half the force steers
    jamb = ring(s2=0.45, s3=0.45, s8=0.45, s9=0.45, s1=0.6, s10=0.4, s0=1.0, s11=1.0)
    assert heading(coming=nothing, sonar=jamb).angle == pytest.approx(math.atan2(-0.2, 1.4))
    shut = ring(s2=0.45, s3=0.45, s8=0.45, s9=0.45, s1=0.6, s10=0.4, s0=0.4, s11=0.4)
    assert heading(coming=nothing, sonar=shut).distance == 0.5, "every way it could steer is shut"


def test_avoid_flees_a_wall_its_body_would_not_clear_though_the_way_is_open() -> None:
    """Reversing towards a goal behind, the pair of sonars either side of the tail sees a metre and
    more, but a wall 0.15 m off the rear quarter (135°) is in the way of the robot's body: its force
    is fled, not only steered by (a bench run scraped along it into a collision). As near, abeam
    (75-105°), it is beside the way: the goal steers."""
    force, goal, nothing = Force(4.24, -6.99), Force(-1.0, 0.04), Force(0.0, 0.0)
    quarter = Sonar((1.34, 1.79, 0.43, 0.15, 0.15, 1.67, 0.96, 0.58, 0.56, 0.54, 0.76, 1.34), 6.0, A0)
    h = Script(load_node("avoid")()).step(0, force=force, coming=nothing, attract=goal, sonar=quarter)["heading"]
    assert isinstance(h, Heading) and h.distance == 0.5 and abs(h.angle) < math.pi / 2, "fled, away from it"
    abeam = Sonar((1.34, 1.79, 0.15, 0.15, 0.43, 1.67, 0.96, 0.58, 0.56, 0.54, 0.76, 1.34), 6.0, A0)
    h = Script(load_node("avoid")()).step(0, force=force, coming=nothing, attract=goal, sonar=abeam)["heading"]
    assert isinstance(h, Heading) and h.distance == pytest.approx(1.0, abs=0.01) and abs(h.angle) > 3.0, (
        "on, to the goal"
    )


def test_feelforce_says_which_part_of_its_force_is_things_coming() -> None:
    """``coming`` is what the lookahead (and a pincer's push) added: nothing, when all is still."""
    ff = Script(load_node("feelforce")())
    for k in range(12):
        t = k * 0.05
        out = ff.step(t, sonar=ring(s0=1.5 - 0.3 * t, s3=0.5), odometry=odo())  # one closing at 0.3 m/s
    still = 0.1 / 0.5**2 * -math.cos(math.radians(105)), 0.1 / 0.5**2 * -math.sin(math.radians(105))
    where = 0.1 / (1.5 - 0.3 * 0.55) ** 2
    force, coming = out["force"], out["coming"]
    assert isinstance(force, Force) and isinstance(coming, Force)
    assert coming.x < 0 and abs(coming.y) < abs(coming.x), "the echo ahead, felt nearer than it is"
    assert force.x - coming.x == pytest.approx(still[0] - where * math.cos(A0))
    assert force.y - coming.y == pytest.approx(still[1] - where * math.sin(A0))
    ff = Script(load_node("feelforce")())
    for k in range(12):
        out = ff.step(k * 0.05, sonar=ring(s0=1.5, s3=0.5), odometry=odo())
    assert out["coming"] == Force(0.0, 0.0) and out["force"] != Force(0.0, 0.0)


def test_integrate_latched_on_a_goal_ignores_another_until_reset() -> None:
    s = Script(load_node("integrate")(latch=1.0))
    g = s.step(0, init=Goal(math.pi / 2, 2.0))["integral"]
    assert g.angle == pytest.approx(math.pi / 2)  # type: ignore[attr-defined]
    g = s.step(1, init=Goal(math.pi / 2 - 0.1, 2.1))["integral"]  # the same door, seen again: refined
    assert g.angle == pytest.approx(math.pi / 2 - 0.1)  # type: ignore[attr-defined]
    g = s.step(2, init=Goal(-math.pi / 2, 2.0))["integral"]  # the door on the other side: waits
    assert g.angle == pytest.approx(math.pi / 2 - 0.1)  # type: ignore[attr-defined]
    s.m.reset()
    g = s.step(3, init=Goal(-math.pi / 2, 2.0))["integral"]
    assert g.angle == pytest.approx(-math.pi / 2)  # type: ignore[attr-defined]


def test_freespace_prefers_the_long_return_that_leads_somewhere_new() -> None:
    s = Script(load_node("freespace")(threshold=2.0, familiar=5.0))
    # sonar 0 (15°) sees 5 m, sonar 6 (195°) sees 4 m: both are freeways; unvisited, the longer wins
    frame = ring(default=1.0, s0=5.0, s6=4.0)
    out = s.step(0, sonar=frame, odometry=odo(0, 0))["freeway"]
    assert isinstance(out, Goal) and out.angle == pytest.approx(A0) and out.distance == 5.0
    # the robot spends a minute where the 5 m return ends: now the other one is more appealing
    for k in range(1, 61):
        s.step(float(k), odometry=odo(4 * math.cos(A0), 4 * math.sin(A0)))
    out = s.step(61.0, sonar=frame, odometry=odo(0, 0))["freeway"]
    assert isinstance(out, Goal) and out.angle == pytest.approx(wrap_angle(A0 + math.pi)) and out.distance == 4.0


def test_freespace_with_heard_finds_a_wall_heard_for_a_minute_as_stale_as_a_place_it_has_been() -> None:
    def after_a_minute(heard: float, s0: float) -> Goal:
        """A minute standing still, sonar 0 on something ``s0`` off and sonar 6 on a post 1 m off;
        then the post is gone and sonar 6 hears a wall 4 m off, never heard before."""
        s = Script(load_node("freespace")(threshold=2.0, familiar=5.0, heard=heard))
        for k in range(1201):
            s.step(k * 0.05, sonar=ring(default=1.0, s0=s0), odometry=odo(0, 0))
        g = s.step(60.05, sonar=ring(default=1.0, s0=s0, s6=4.0), odometry=odo(0, 0))["freeway"]
        assert isinstance(g, Goal)
        return g

    g = after_a_minute(heard=0.25, s0=5.0)  # the wall 5 m off, heard all along, is stale: the new one wins
    assert g.distance == 4.0 and g.angle == pytest.approx(wrap_angle(A0 + math.pi))
    assert after_a_minute(heard=0.0, s0=5.0).distance == 5.0, "off (the default), the longer return wins"
    assert after_a_minute(heard=0.25, s0=6.0).distance == 6.0, "the ring's range is no echo: open floor is never heard"


def test_feelforce_caught_between_two_things_coming_pushes_aside_to_the_side_with_more_room() -> None:
    def feel(behind: float, frames: int = 13, **params: float) -> tuple[Force, str]:
        ff = Script(load_node("feelforce")(**params))
        f = Force(0.0, 0.0)
        for k in range(frames):  # at 20 Hz: one coming head-on at 0.3 m/s, one from behind at ``behind``
            t = k * 0.05
            ahead, back = 1.4 - 0.3 * t, 1.2 - behind * t
            # a wall 0.8 m off on the left (75° and 105°), open floor on the right
            sonar = ring(s0=ahead, s11=ahead, s5=back, s6=back, s2=0.8, s3=0.8)
            f = ff.step(t, sonar=sonar, odometry=odo())["force"]  # type: ignore[assignment]
        return f, ff.m.state

    f, state = feel(behind=0.3)
    assert state == "pinched" and f.y < -2 * abs(f.x), "square to their line, to the right, where the room is"
    plain, state = feel(behind=0.3, pincer=181.0)  # no pincer: the wall's push is all there is aside
    assert state == "approached" and f.y < 5 * plain.y < 0
    assert feel(behind=0.0)[1] == "approached", "a post behind is no jaw"
    assert feel(behind=0.3, frames=10)[1] == "approached", "two echoes for a moment are not yet a pincer"

    # driving away from something that keeps up: a still thing behind falls back at the robot's speed
    def drive(behind: float, s5: float) -> str:
        ff = Script(load_node("feelforce")())
        for k in range(15):
            t = k * 0.05
            ahead = 1.4 - 0.6 * t  # coming head-on at 0.3 m/s, the robot driving at it at 0.3 m/s
            sonar = ring(s0=ahead, s11=ahead, s5=s5 - behind * t, s6=1.0 - behind * t, s2=0.8, s3=0.8)
            ff.step(t, sonar=sonar, odometry=odo(x=0.3 * t, s=0.3 * t))
        return ff.m.state

    assert drive(behind=0.0, s5=1.0) == "pinched", "one keeping its range behind is coming at the robot's speed"
    assert drive(behind=-0.3, s5=1.0) == "approached", "a post falling behind is not"
    assert drive(behind=0.0, s5=3.0) == "approached", "nor a wall alongside, seen by one of the two beams behind"
    # the side taken is kept, in the odometry frame, a while after the jaws are no longer judged (the
    # robot turned 0.5 rad left towards the way out: the push still points where it did)
    ff = Script(load_node("feelforce")())
    for k in range(13):
        t = k * 0.05
        ff.step(t, sonar=ring(s0=1.4 - 0.3 * t, s5=1.2 - 0.3 * t, s2=0.8, s3=0.8), odometry=odo())
    turned = ff.step(0.9, sonar=ring(), odometry=odo(th=0.5))["force"]
    assert ff.m.state == "pinched"
    assert math.atan2(turned.y, turned.x) == pytest.approx(-math.pi / 2 - 0.5, abs=0.05)  # type: ignore[attr-defined]
    ff.step(1.7, sonar=ring(), odometry=odo(th=0.5))
    assert ff.m.state == "feeling", "and let go when the pincer has not been seen for pincer_hold"


def test_feelforce_feels_a_thing_keeping_up_with_a_fleeing_robot_as_coming() -> None:
    """Driving away from something as fast as it comes, no beam sees it closing; a still thing behind
    falls back. Felt only where it is, the flight from it would end the moment it worked."""

    def flee(behind: float) -> tuple[float, str]:
        ff = Script(load_node("feelforce")())
        f = Force(0.0, 0.0)
        for k in range(15):  # the robot drives off at 0.3 m/s; behind it (165° and 195°) the thing's range
            t = k * 0.05
            d = 0.8 - behind * t
            f = ff.step(t, sonar=ring(s5=d, s6=d), odometry=odo(x=0.3 * t, s=0.3 * t))["force"]  # type: ignore[assignment]
        return math.hypot(f.x, f.y), ff.m.state  # type: ignore[attr-defined]

    kept, state = flee(behind=0.0)
    post, still = flee(behind=-0.3)
    assert state == "approached" and still == "feeling"
    assert kept > 1.2 > post, "the one keeping up makes RUNAWAY flee on; the post falling behind does not"


def test_feelforce_takes_sonar_noise_for_no_approach_and_a_slow_mover_for_one() -> None:
    """2 cm of range noise, judged from two frames half a second apart, is ±0.06 m/s: of a standing
    robot's twelve echoes one seemed to close faster than 0.1 m/s in about a third of the frames."""
    rng = random.Random(7)

    def stand(closing: float, frames: int = 200) -> list[str]:
        ff = Script(load_node("feelforce")())
        states = []
        for k in range(frames):
            t = k * 0.05
            r = [1.0 + rng.gauss(0.0, 0.02) for _ in range(12)]  # still things all round, 1 m off
            r[0] -= closing * t  # and one coming at ``closing``
            ff.step(t, sonar=Sonar(tuple(r), 6.0, A0), odometry=odo())
            states.append(ff.m.state)
        return states

    assert stand(closing=0.0).count("approached") <= 4, "noise is not something coming (1 in 50 frames at most)"
    came = stand(closing=0.2, frames=40)
    assert came[-20:].count("approached") >= 18, "a mover at 0.2 m/s is"


def test_feelforce_judges_approach_while_the_robot_turns_in_place() -> None:
    """Turning in place, the beams sweep round: each is compared with the beams that looked its way a
    whole number of spacings ago, where a still surface's range has not changed."""

    def turn(rate: float, seen: Callable[[float], dict[float, float]], frames: int = 40) -> list[str]:
        ff = Script(load_node("feelforce")())
        states = []
        for k in range(frames):
            t = k * 0.05
            # a beam sees a thing (world bearing: range) when its axis is within 25° of it: each thing
            # is wide enough for one or two beams, and comes into a beam's cone as it swings round
            things = seen(t)
            near = [
                [d for a, d in things.items() if abs(wrap_angle(A0 + i * math.pi / 6 + rate * t - a)) < 0.44]
                for i in range(12)
            ]
            ff.step(t, sonar=Sonar(tuple(min(d or [6.0]) for d in near), 6.0, A0), odometry=odo(th=rate * t))
            states.append(ff.m.state)
        return states

    def coming(closing: float) -> Callable[[float], dict[float, float]]:
        return lambda t: {0.0: 1.4 - closing * t, math.pi / 2: 0.8}  # and a wall at 90°, 0.8 m off

    for rate in (1.0, -1.8):
        assert turn(rate, coming(0.3), frames=13)[-1] == "approached"
        assert "approached" not in turn(rate, coming(0.0), frames=13)
    # still things at several ranges, coming into a cone as it swings: none is coming
    still = {0.0: 1.2, math.radians(40): 0.9, math.radians(200): 0.7, math.radians(230): 1.1}
    for rate in (0.4, 0.7, 1.0, -1.0, 1.8, -1.8):
        assert "approached" not in turn(rate, lambda t: still), rate


def test_feelforce_feels_an_approaching_echo_where_it_will_be_but_not_its_own_motion() -> None:
    def feel(ff: Script, moving: bool) -> list[float]:
        out = []
        for k in range(11):  # 0.5 s of frames at 20 Hz, the echo ahead 0.15 m nearer each 0.5 s
            t = k * 0.05
            d = 1.5 - 0.3 * t
            # moving: the robot drove that 0.15 m itself (odometry says so); else something came at it
            pose = odo(x=0.3 * t if moving else 0.0, s=0.3 * t if moving else 0.0)
            f = ff.step(t, sonar=ring(s0=d, s11=d), odometry=pose)["force"]
            out.append(math.hypot(f.x, f.y))  # type: ignore[attr-defined]
        return out

    still = Script(load_node("feelforce")(lookahead=1.5))
    came = feel(still, moving=False)
    drove = feel(Script(load_node("feelforce")(lookahead=1.5)), moving=True)
    plain = feel(Script(load_node("feelforce")(lookahead=0.0)), moving=False)
    assert drove[-1] == pytest.approx(plain[-1]), "the robot's own approach is not something coming"
    assert came[0] == pytest.approx(plain[0]), "judged only over a window"
    assert came[-1] > 1.5 * plain[-1] and still.m.state == "approached"

    def drive_at(sonar: str, closing: float, start: float = 1.5) -> str:
        ff = Script(load_node("feelforce")(lookahead=1.5))
        for k in range(11):  # the robot drives at 0.3 m/s; the echo's range shrinks at ``closing``
            t = k * 0.05
            ff.step(t, sonar=ring(**{sonar: start - closing * t}), odometry=odo(x=0.3 * t, s=0.3 * t))
        return ff.m.state

    # moving, with something coming head-on: along the path the robot's own share is taken out
    assert drive_at("s0", 0.6) == "approached" and drive_at("s0", 0.3 * math.cos(A0)) == "feeling"
    # behind: a wall alongside keeps its range (no approach), what closes at all is catching up
    assert drive_at("s6", 0.0) == "feeling" and drive_at("s6", 0.3) == "approached"
    # square to the path (s3, 105°): a mover from the side within a metre; farther, or oblique, not judged
    assert drive_at("s3", 0.3, start=0.9) == "approached" and drive_at("s3", 0.0, start=0.9) == "feeling"
    assert drive_at("s3", 0.15, start=0.9) == "feeling"  # steering towards a wall at 25°: not something coming
    assert drive_at("s3", 0.6) == "feeling" and drive_at("s1", 0.6, start=0.9) == "feeling"
