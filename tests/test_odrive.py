"""The odrive backend at the protocol level: what it sends, decoded with cantools against ODrive's
official CAN Simple DBC files (firmware 0.5.6 and 0.6.10), the published test vector, and the backend
against the ODrive emulator across a real socketcand-protocol CAN hub (python-can on both ends):
arming, driving with direction and gearing, a lost heartbeat, an axis error, a reboot, garbage."""

from __future__ import annotations

import struct
from collections.abc import Iterator
from pathlib import Path

import cantools
import pytest
from conftest import pump

from subsume.errors import ConfigError
from subsume.hardware import odrive as cs
from subsume.hardware.emulate.canhub import CanHub
from subsume.hardware.emulate.odrive import ODriveEmulator
from subsume.hardware.odrive import ODriveBase

DBC = Path(__file__).resolve().parent / "data" / "odrive"  # shipped: see data/odrive/README.md
DBCS = {"0.5": DBC / "odrive-cansimple.dbc", "0.6": DBC / "odrive-cansimple-0.6.10.dbc"}


def test_set_input_vel_matches_the_published_example() -> None:
    # node 1, 1.5 turns/s: id 0x02D, data 00 00 c0 3f 00 00 00 00
    assert cs.set_input_vel(1, 1.5) == (0x2D, bytes.fromhex("0000c03f00000000"))
    assert cs.arbitration_id(1, 0x0C) == 0x2C


@pytest.mark.parametrize("fw", ["0.5", "0.6"])
def test_commands_decode_with_odrives_dbc(fw: str) -> None:
    db = cantools.database.load_file(str(DBCS[fw]))

    def decode(frame: tuple[int, bytes], node: int) -> tuple[str, dict[str, object]]:
        arb, data = frame
        msg = db.get_message_by_frame_id(arb - (node << 5))  # the DBC describes axis 0
        return msg.name, msg.decode(data, decode_choices=False)

    assert decode(cs.set_input_vel(3, -0.75, 0.25), 3) == (
        "Axis0_Set_Input_Vel",
        {"Input_Vel": -0.75, "Input_Torque_FF": 0.25},
    )
    name, sig = decode(cs.set_axis_state(2, cs.AXIS_CLOSED_LOOP), 2)
    assert name == "Axis0_Set_Axis_State" and sig["Axis_Requested_State"] == 8
    name, sig = decode(cs.set_controller_mode(0, cs.VELOCITY_CONTROL, 2), 0)
    assert name == "Axis0_Set_Controller_Mode" and sig == {"Control_Mode": 2, "Input_Mode": 2}
    arb, data = cs.clear_errors(5, fw)
    msg = db.get_message_by_frame_id(arb - (5 << 5))
    assert msg.name == "Axis0_Clear_Errors" and len(data) == msg.length


@pytest.mark.parametrize("fw", ["0.5", "0.6"])
def test_heartbeats_encoded_by_the_dbc_decode_here(fw: str) -> None:
    db = cantools.database.load_file(str(DBCS[fw]))
    hb = db.get_message_by_name("Axis0_Heartbeat")
    sig = {s.name: 0 for s in hb.signals}
    sig.update(Axis_Error=0x800, Axis_State=8)
    got = cs.decode_heartbeat(hb.encode(sig))
    assert (got.axis_error, got.axis_state) == (0x800, 8)
    enc = db.get_message_by_name("Axis0_Get_Encoder_Estimates")
    assert cs.decode_encoder_estimates(enc.encode({"Pos_Estimate": 12.5, "Vel_Estimate": -1.0})) == (12.5, -1.0)


def test_config_errors_name_the_entry() -> None:
    with pytest.raises(ConfigError, match=r"hw.toml: odrive\.right_node"):
        ODriveBase.from_config({"left_node": 2, "right_node": 2}, "hw.toml")
    with pytest.raises(ConfigError, match=r"odrive\.left_direction"):
        ODriveBase.from_config({"left_direction": 0}, "hw.toml")
    with pytest.raises(ConfigError, match=r"odrive\.wheel_radius"):
        ODriveBase.from_config({"wheel_radius": "big"}, "hw.toml")
    with pytest.raises(ConfigError, match=r"unknown entry nodes"):
        ODriveBase.from_config({"nodes": [0, 1]}, "hw.toml")


# -- the backend against the emulator, across the CAN hub -----------------------------------------------


@pytest.fixture
def hub() -> Iterator[CanHub]:
    h = CanHub().start()
    try:
        yield h
    finally:
        h.close()


def can_kwargs(hub: CanHub) -> dict[str, object]:
    return {"interface": "socketcand", "host": "127.0.0.1", "port": hub.port, "channel": "can0", "tcp_tune": True}


@pytest.fixture
def emu(hub: CanHub) -> Iterator[ODriveEmulator]:
    e = ODriveEmulator(can_kwargs(hub), (3, 4), encoder_period=0.02).start()
    try:
        yield e
    finally:
        e.close()


@pytest.fixture
def base(hub: CanHub, emu: ODriveEmulator) -> Iterator[ODriveBase]:
    b = ODriveBase(can_kwargs(hub), left_node=3, right_node=4, wheel_radius=0.1, gear_ratio=2.0, heartbeat_timeout=0.3)
    try:
        yield b
    finally:
        b.close()


def turns(v_wheel: float) -> float:
    return v_wheel / (2 * 3.141592653589793 * 0.1) * 2.0


def test_it_arms_both_axes_and_drives_them_mirrored(emu: ODriveEmulator, base: ODriveBase) -> None:
    assert pump(base, lambda: base.fault is None, v=0.2)
    ax = emu.snapshot()
    assert all(a.state == cs.AXIS_CLOSED_LOOP and a.control_mode == cs.VELOCITY_CONTROL for a in ax.values())
    assert pump(base, lambda: abs(emu.snapshot()[4].input_vel - turns(0.2)) < 1e-4, v=0.2)
    assert abs(emu.snapshot()[3].input_vel + turns(0.2)) < 1e-4  # the left motor is mirrored
    # the order a driver must keep: velocity mode before closed loop
    cmds = [c for c, _ in emu.snapshot()[3].received]
    assert cmds.index(cs.SET_CONTROLLER_MODE) < cmds.index(cs.SET_AXIS_STATE)
    assert pump(base, lambda: base.odo.s > 0.05, v=0.2)
    assert abs(base.odo.theta) < 0.05 and base.odo.x > 0.04  # forward, straight: the signs are right


def test_a_lost_heartbeat_zeroes_both_wheels_until_it_returns(emu: ODriveEmulator, base: ODriveBase) -> None:
    assert pump(base, lambda: base.fault is None and emu.snapshot()[4].input_vel > 0, v=0.2)
    emu.silence(0.8)
    assert pump(base, lambda: base.fault is not None and "heartbeat" in base.fault, v=0.2)
    assert pump(base, lambda: all(a.input_vel == 0 for a in emu.snapshot().values()), v=0.2)
    assert base.health()["heartbeat_lost"] >= 1
    assert pump(base, lambda: base.fault is None and emu.snapshot()[4].input_vel > 0, v=0.2)


def test_an_axis_error_stops_both_wheels_until_reset(emu: ODriveEmulator, base: ODriveBase) -> None:
    assert pump(base, lambda: base.fault is None and emu.snapshot()[4].input_vel > 0, v=0.2)
    emu.fail(4, 0x800)
    assert pump(base, lambda: base.fault is not None and "0x00000800" in base.fault, v=0.2)
    assert pump(base, lambda: emu.snapshot()[3].input_vel == 0, v=0.2)  # the healthy wheel stops too
    assert base.health()["axis_errors"] == 1
    base.reset()
    assert pump(base, lambda: base.fault is None and emu.snapshot()[4].state == cs.AXIS_CLOSED_LOOP, v=0.2)
    assert any(c == cs.CLEAR_ERRORS for c, _ in emu.snapshot()[4].received)


def test_a_rebooted_axis_is_armed_again(emu: ODriveEmulator, base: ODriveBase) -> None:
    assert pump(base, lambda: base.fault is None, v=0.1)
    emu.reboot(3)
    assert pump(base, lambda: emu.snapshot()[3].state == cs.AXIS_IDLE or base.health()["rearms"] > 1, v=0.1)
    assert pump(base, lambda: base.fault is None and emu.snapshot()[3].state == cs.AXIS_CLOSED_LOOP, v=0.1)


def test_garbage_frames_are_counted_and_ignored(emu: ODriveEmulator, base: ODriveBase) -> None:
    assert pump(base, lambda: base.fault is None)
    emu.garbage(60)
    assert pump(base, lambda: base.health()["garbage_frames"] > 0 and base.health()["foreign_frames"] > 0)
    x = base.odo.x
    assert pump(base, lambda: base.odo.x > x + 0.02, v=0.2)  # still driving, odometry not poisoned
    assert base.fault is None


def test_close_zeroes_and_idles_both_axes(emu: ODriveEmulator, base: ODriveBase) -> None:
    assert pump(base, lambda: emu.snapshot()[4].input_vel > 0, v=0.2)
    base.close()  # returns once the axes' heartbeats say idle: the last frames arrived across the hub
    assert all(a.state == cs.AXIS_IDLE and a.input_vel == 0 for a in emu.snapshot().values())
    last = emu.snapshot()[4].received[-2:]
    assert last == [
        (cs.SET_INPUT_VEL, struct.pack("<ff", 0, 0)),
        (cs.SET_AXIS_STATE, cs.set_axis_state(4, cs.AXIS_IDLE)[1]),
    ]
