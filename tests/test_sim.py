"""The simulated world: sonar geometry against analytic cases, encoders and odometry, collisions,
world files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from subsume.errors import ConfigError
from subsume.hardware.simbase import sim_base
from subsume.sim import gen, sonar, world
from subsume.sim.simulator import RobotSpec, Simulator

R = 0.2


def segs(*s: tuple[float, float, float, float]) -> np.ndarray:
    return np.array(s, dtype=float).reshape(-1, 4)


def test_a_wall_straight_ahead_is_at_its_distance() -> None:
    ring = sonar.SonarRing()
    wall = segs((2.0, -5.0, 2.0, 5.0))
    r = sonar.read(ring, (0.0, 0.0, 0.0), R, wall)
    # the front two sonars (±15°): their cones reach straight ahead, so the nearest echo is at 2 - R
    assert r[0] == pytest.approx(2.0 - R) and r[11] == pytest.approx(2.0 - R)
    # sonar at 45° (cone 30..60°): nearest point of the wall inside the cone is along its 30° ray
    assert r[1] == pytest.approx(2.0 / math.cos(math.radians(30)) - R, rel=1e-3)
    # sonars looking away see nothing
    assert r[5] == ring.max_range and r[6] == ring.max_range


def test_a_wall_at_an_angle() -> None:
    ring = sonar.SonarRing()
    th = math.radians(40)  # a wall 1.5 m away whose normal is at 40° from the nose
    n = np.array([math.cos(th), math.sin(th)])
    p = 1.5 * n
    t = np.array([-n[1], n[0]]) * 10
    r = sonar.read(ring, (0.0, 0.0, 0.0), R, segs((*(p - t), *(p + t))))
    # the sonar at 45° has 40° inside its cone: it reads the perpendicular distance
    assert r[1] == pytest.approx(1.5 - R, abs=1e-9) or r[1] == pytest.approx(
        1.5 / math.cos(math.radians(5)) - R, rel=2e-3
    )
    assert min(r) == pytest.approx(r[1])


def test_range_limits() -> None:
    ring = sonar.SonarRing(min_range=0.15, max_range=6.0)
    near = sonar.read(ring, (0.0, 0.0, 0.0), R, segs((0.25, -1, 0.25, 1)))
    assert near[0] == 0.15
    far = sonar.read(ring, (0.0, 0.0, 0.0), R, segs((9.0, -1, 9.0, 1)))
    assert far[0] == 6.0


def door_world(gap: float) -> np.ndarray:
    """A wall along y = 1 (to the robot's left) with a door of width ``gap`` centred at x = 0."""
    return segs((-10.0, 1.0, -gap / 2, 1.0), (gap / 2, 1.0, 10.0, 1.0), (-10.0, 6.0, 10.0, 6.0))


@pytest.mark.parametrize(
    ("distance", "visible"),
    [(0.6, True), (1.0, True), (2.5, False), (4.0, False)],
)
def test_a_door_is_a_long_return_only_within_a_range_of_distances(distance: float, visible: bool) -> None:
    """From near, the abeam sonar's 30° beam fits through a 1.2 m door; from far, the jambs fill it."""
    ring = sonar.SonarRing()
    wall = door_world(1.2)
    # robot facing +x with the door to its left (sonar 2 looks at 75°, sonar 3 at 105°)
    y = 1.0 - distance
    r = sonar.read(ring, (0.0, y, 0.0), R, wall)
    through = max(r[2], r[3])  # an echo from well beyond the wall came through the door
    assert (through > distance - R + 1.0) == visible, (distance, r)


def test_encoders_and_odometry_follow_the_motion() -> None:
    w = world.parse({"wall": [{"points": [[-50, -50], [50, -50], [50, 50], [-50, 50], [-50, -50]]}]})
    spec = RobotSpec()
    sim = Simulator(w, robot=spec)
    sim.command(0.3, 0.0)
    for _ in range(300):
        sim.step()
    x, y, _ = sim.pose
    left, right = sim.encoders
    assert left == right and left == pytest.approx(x * spec.ticks_per_m, abs=2)
    r = sim.read()
    ox, oy, oth, s, v, _ = r.odometry
    assert ox == pytest.approx(x, abs=1e-3) and oy == pytest.approx(y, abs=1e-3) and s == pytest.approx(x, abs=1e-3)
    assert v == pytest.approx(0.3)
    sim.command(0.0, 1.0)
    for _ in range(200):
        sim.step()
    _, _, th = sim.pose
    _, _, oth, _, _, _ = sim.read().odometry
    assert oth == pytest.approx(th, abs=0.01)
    left, right = sim.encoders
    assert right - left == pytest.approx(th * spec.wheel_base * spec.ticks_per_m, rel=0.02)


def test_a_collision_is_counted_once_per_contact() -> None:
    w = world.parse({"start": {"x": 0, "y": 0}, "wall": [{"points": [[1, -5], [1, 5]]}]})
    sim = Simulator(w)
    sim.command(0.4, 0.0)
    for _ in range(400):
        sim.step()
    assert sim.collisions == 1
    assert sim.clearance() < 0.01
    sim.command(-0.4, 0.0)
    for _ in range(200):
        sim.step()
    assert sim.contacts == 0
    sim.command(0.4, 0.0)
    for _ in range(400):
        sim.step()
    assert sim.collisions == 2


def drive_for(things: dict[str, object], y: float, v: float, steps: int) -> tuple[int, float]:
    """Collisions and the nearest clearance of a robot started at (0, ``y``) facing +x, driven at ``v``."""
    sim = Simulator(world.parse({"start": {"x": 0, "y": y}, **things}))
    sim.command(v, 0.0)
    nearest = math.inf
    for _ in range(steps):
        sim.step()
        nearest = min(nearest, sim.clearance())
    return sim.collisions, nearest


@pytest.mark.parametrize(
    "things, drive",
    [
        ({"wall": [{"points": [[0.5, -5], [0.5, 5]]}]}, 0.4),  # driven on into a wall
        # a cart that comes on at a standing robot and parks where the robot's middle was
        (
            {
                "wall": [{"points": [[5, -5], [5, 5]]}],
                "mover": [{"size": [0.4, 0.4], "path": [[-1.5, 0.0], [-0.1, 0.0]], "speed": 0.35}],
            },
            0.0,
        ),
    ],
)
def test_bodies_in_contact_touch_and_do_not_sink_into_each_other(things: dict[str, object], drive: float) -> None:
    """pymunk's default collision slop lets shapes overlap by 0.1 m, half the robot's radius: a robot
    driven into a wall, or one a cart parked on, sat up to 12 cm inside it, and could not turn."""
    collisions, deepest = drive_for(things, 0.0, drive, 800)
    assert collisions == 1
    assert -0.01 < deepest < 0.0


@pytest.mark.parametrize(
    "things",
    [
        {"wall": [{"points": [[1, -5], [1, 0]]}]},  # passing 3 cm beyond a wall's end
        {"box": [{"center": [1, -0.5], "size": [1, 1]}], "wall": [{"points": [[5, -5], [5, -4]]}]},  # off a crate
    ],
)
def test_the_body_meets_what_the_sonars_see(things: dict[str, object]) -> None:
    """A robot driving past a wall's end or a crate 3 cm off what the sonars see of it does not touch
    it (the bodies once had a 5 cm skin the sonars did not see: round caps, crates larger all round)."""
    collisions, nearest = drive_for(things, 0.23, 0.4, 600)
    assert collisions == 0
    assert 0.02 < nearest < 0.04
    assert drive_for(things, 0.19, 0.4, 600)[0] == 1  # 1 cm into it: a collision


def test_moving_obstacles_follow_their_path() -> None:
    m = world.Mover((0.5, 0.5), ((0, 0), (2, 0), (2, 2)), speed=1.0, start=1.0)
    assert m.position(0.5) == (0, 0)
    assert m.position(2.0) == pytest.approx((1.0, 0.0))
    assert m.position(4.0) == pytest.approx((2.0, 1.0))
    assert m.position(99) == (2, 2)


@pytest.mark.parametrize("name", world.available())
def test_shipped_worlds_load(name: str) -> None:
    w = world.load(name)
    assert w.walls and w.rooms
    assert w.room_at(w.start[:2]) is not None, "the robot starts inside a room"
    assert gen.check(w) == [], "fair as a generated world is: the start free, every room reachable"


@pytest.mark.parametrize(
    ("text", "entry"),
    [
        ("wall = 3", "wall"),
        ('[[wall]]\npoints = [[0, 0], [1, "a"]]', "wall[0].points[1]"),
        ("[[wall]]\npoints = [[0, 0]]", "wall[0].points"),
        ("[[wall]]\npoints = [[0, 0], [1, 1]]\n[[box]]\ncenter = [1, 1]\nsize = [0, 1]", "box[0].size"),
        (
            "[[wall]]\npoints = [[0, 0], [1, 1]]\n[[mover]]\nsize = [1, 1]\npath = [[0, 0]]\nspeed = -1",
            "mover[0].speed",
        ),
        ("[[wall]]\npoints = [[0, 0], [1, 1]]\n[[room]]\npolygon = [[0, 0], [1, 0], [1, 1]]", "room[0].name"),
        ("colour = 'red'", "colour"),
        ('start = { x = "here" }\n[[wall]]\npoints = [[0, 0], [1, 1]]', "start.x"),
        ("", "wall"),
        ("[[wall\n", ""),
        ("[[wall]]\npoints = [[0, 0], [1, 1]]\n[[box]]\ncenter = [1, 1]\nsize = [1, 1]\nangel = 0.3", "box[0].angel"),
        ("start = { x = 1, y = 1, heading = 0 }\n[[wall]]\npoints = [[0, 0], [1, 1]]", "start.heading"),
        (
            "[[wall]]\npoints = [[0, 0], [1, 1]]\n[[mover]]\nsize = [1, 1]\npath = [[0, 0]]\nspeed = 1\nloop = 'no'",
            "mover[0].loop",
        ),
        ("[[wall]]\npoints = [[0, 0], [1, 1]]\n[[door]]\nname = 3\npoints = [[0, 0], [1, 1]]", "door[0].name"),
    ],
)
def test_bad_world_files_name_file_and_entry(tmp_path: Path, text: str, entry: str) -> None:
    p = tmp_path / "w.toml"
    p.write_text(text)
    with pytest.raises(ConfigError) as err:
        world.load(str(p))
    assert str(p) in str(err.value) and entry in str(err.value)


@pytest.mark.parametrize(
    ("thing", "named"),
    [
        ("[[wall]]\npoints = [[0, 0.85], [5, 0.85]]", "the wall from (0, 0.85) to (5, 0.85)"),
        ("[[box]]\ncenter = [1.3, 1]\nsize = [0.3, 0.3]\nangle = 0.5", "box[0]"),
        ("[[mover]]\nsize = [0.3, 0.3]\npath = [[1, 1.3], [4, 1.3]]\nspeed = 0.3\nstart = 5.0", "mover[0]"),
    ],
)
def test_a_start_the_robot_cannot_stand_on_is_a_config_error(tmp_path: Path, thing: str, named: str) -> None:
    """Not a collision at t = 0 counted against the robot: the file is wrong, and says where."""
    p = tmp_path / "w.toml"
    p.write_text(
        f"start = {{ x = 1, y = 1 }}\n[[wall]]\npoints = [[-1, -1], [6, -1], [6, 6], [-1, 6], [-1, -1]]\n{thing}"
    )
    w = world.load(str(p))
    for make in (lambda: Simulator(w), lambda: sim_base(w, seed=3)):
        with pytest.raises(ConfigError) as err:
            make()
        assert str(p) in str(err.value) and "start" in str(err.value) and named in str(err.value)


def test_a_start_jittered_into_a_wall_runs_from_the_start_as_written(tmp_path: Path) -> None:
    """The noise moves the start by up to 10 cm: a start 2 cm clear of a wall must still run."""
    p = tmp_path / "w.toml"
    p.write_text("start = { x = 1, y = 0.27 }\n[[wall]]\npoints = [[-1, 0], [6, 0], [6, 6], [-1, 6], [-1, 0]]")
    w = world.load(str(p))
    starts = {sim_base(w, seed=s).sim.pose[:2] for s in range(20)}
    assert (1.0, 0.27) in {(round(x, 6), round(y, 6)) for x, y in starts}, "some seed jitters it into the wall"
    assert len(starts) > 1, "the others are jittered"


def test_unknown_world() -> None:
    with pytest.raises(ConfigError, match="shipped worlds"):
        world.load("atlantis")


def test_a_world_that_names_no_rooms_is_covered_over_the_floor_the_robot_can_reach() -> None:
    """Two 4 x 4 m rooms with no door between them, and a crate: only the start's room is floor."""
    from subsume.sim import score

    w = world.parse(
        {
            "start": {"x": 1.0, "y": 1.0},
            "wall": [{"points": [[0, 0], [8, 0], [8, 4], [0, 4], [0, 0]]}, {"points": [[4, 0], [4, 4]]}],
            "box": [{"center": [2.5, 2.5], "size": [1.0, 1.0]}],
        }
    )
    pts = score.floor(w)
    assert len(pts) and (pts[:, 0] < 4).all(), "the sealed room is not the robot's floor"
    assert not ((abs(pts[:, 0] - 2.5) < 0.4) & (abs(pts[:, 1] - 2.5) < 0.4)).any(), "nor is the crate"
    xs, ys = np.linspace(0.5, 3.5, 50), np.full(50, 0.6)  # one pass along the bottom of the room
    assert 0.1 < score.coverage(w, xs, ys) < 0.5


def test_coverage_counts_each_floor_point_within_reach_of_the_path_once() -> None:
    """Coverage marks grid points near each point of the path (not every point against every other,
    which took minutes in a 100 m hall): the same fraction as checking every floor point against
    the whole path, for a wandering path that runs off the floor too."""
    from subsume.sim import score

    w = world.parse(
        {
            "start": {"x": 1.0, "y": 1.0},
            "wall": [{"points": [[0, 0], [7, 0], [7, 5], [0, 5], [0, 0]]}],
            "room": [{"name": "r", "polygon": [[0, 0], [7, 0], [7, 5], [0, 5]]}],
        }
    )
    rng = np.random.default_rng(3)
    xs, ys = np.cumsum(rng.normal(0, 0.2, (2, 900)), axis=1) + np.array([[3.5], [2.5]])
    pts = score.floor(w)
    near = ((pts[:, None, 0] - xs[None]) ** 2 + (pts[:, None, 1] - ys[None]) ** 2 <= 0.25).any(1)
    assert 0.05 < near.mean() < 0.95 and (xs.min() < 0 or ys.min() < 0 or xs.max() > 7 or ys.max() > 5)
    assert score.coverage(w, xs, ys) == near.mean()
