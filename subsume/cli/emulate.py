"""``subsume emulate``: motor-base emulators, to try a backend (and break it) without the robot.

Each runs until Ctrl-C and reads fault commands on stdin, one per line (``help`` lists them).
"""

from __future__ import annotations

import dataclasses
import json
import sys
import threading
from collections.abc import Callable
from typing import Annotated, Any

import typer

from ..hardware import backend_class
from ..signals import stop_event_on_signals
from .common import errors

app = typer.Typer(help="Device emulators: a Create 2 on a pty, ODrives on CAN, a CAN hub.", no_args_is_help=True)


def _serve(commands: dict[str, Callable[..., Any]], state: Callable[[], Any]) -> None:
    """Run fault commands from stdin until EOF or a signal."""
    done = threading.Event()
    stop_event_on_signals(done)

    def read() -> None:
        for line in sys.stdin:
            words = line.split()
            if not words:
                continue
            name, args = words[0], words[1:]
            if name == "state":
                print(json.dumps(state(), default=str), flush=True)
            elif name in commands:
                try:
                    commands[name](*(float(a) if "." in a else int(a, 0) for a in args))
                    print(f"ok {name}", flush=True)
                except (TypeError, ValueError) as err:
                    print(f"error: {name}: {err}", flush=True)
            else:
                print(f"commands: {', '.join([*commands, 'state'])}", flush=True)

    threading.Thread(target=read, daemon=True).start()
    done.wait()


@app.command("create2")
@errors
def create2(
    link: Annotated[str, typer.Option("--link", help="Path of the serial port the backend opens.")] = "/tmp/create2",
) -> None:
    """An iRobot Create 2 on a pseudo-terminal: `subsume up level0 --backend create2 --port LINK`."""
    backend_class("create2")  # a missing pyserial is an error that says what to install
    from ..hardware.emulate.create2 import Create2Emulator

    emu = Create2Emulator(link).start()
    typer.echo(f"create2 emulator on {emu.path} (faults on stdin: bump L R, drop L R, garbage N, ...)")
    try:
        _serve(
            {
                "bump": lambda left, right: emu.bump(bool(left), bool(right)),
                "drop": lambda left, right: emu.wheel_drop(bool(left), bool(right)),
                "garbage": emu.garbage,
                "corrupt": emu.corrupt,
                "silence": emu.silence,
                "reset": emu.reset,
                "unplug": emu.unplug,
                "plug": emu.plug,
            },
            lambda: {k: v for k, v in dataclasses.asdict(emu.snapshot()).items() if k != "commands"},
        )
    finally:
        emu.close()


@app.command("canhub")
@errors
def canhub(
    port: Annotated[int, typer.Option("--port", help="TCP port on 127.0.0.1 (socketcand protocol).")] = 29536,
) -> None:
    """A CAN bus for machines without SocketCAN: python-can's socketcand interface connects to it."""
    from ..hardware.emulate.canhub import CanHub

    hub = CanHub(port=port)
    typer.echo(f"CAN hub on 127.0.0.1:{hub.port}: --can-interface socketcand --port {hub.port} --channel can0")
    hub.start()
    try:
        _serve({}, lambda: {"frames": hub.frames, "bad": hub.bad})
    finally:
        hub.close()


@app.command("odrive")
@errors
def odrive(
    can_interface: Annotated[str, typer.Option("--can-interface")] = "socketcand",
    channel: Annotated[str, typer.Option("--channel")] = "can0",
    port: Annotated[int, typer.Option("--port", help="socketcand: the hub's TCP port.")] = 29536,
    nodes: Annotated[list[int] | None, typer.Option("--node", help="Axis node id (repeatable).")] = None,
    firmware: Annotated[str, typer.Option("--firmware", help="Heartbeat layout: 0.5 or 0.6.")] = "0.6",
) -> None:
    """Two ODrive axes on CAN (CAN Simple): `subsume up level0 --backend odrive ...`."""
    backend_class("odrive")  # a missing python-can is an error that says what to install
    from ..hardware.emulate.odrive import ODriveEmulator

    bus: dict[str, Any] = {"interface": can_interface, "channel": channel}
    if can_interface == "socketcand":
        bus.update(host="127.0.0.1", port=port, tcp_tune=True)
    emu = ODriveEmulator(bus, tuple(nodes or (0, 1)), firmware=firmware).start()
    typer.echo(f"odrive emulator, nodes {', '.join(map(str, emu.axes))}, on {can_interface}:{channel}")
    try:
        _serve(
            {"fail": emu.fail, "silence": emu.silence, "reboot": emu.reboot, "garbage": emu.garbage},
            lambda: {n: {k: v for k, v in a.__dict__.items() if k != "received"} for n, a in emu.snapshot().items()},
        )
    finally:
        emu.close()
