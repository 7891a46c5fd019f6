"""The deployment configs in deploy/ are valid Zenoh configurations, and the builder reads them."""

from __future__ import annotations

from pathlib import Path

import pytest
import zenoh

from subsume.bus import config

DEPLOY = Path(__file__).resolve().parent.parent / "deploy"


@pytest.mark.parametrize("path", sorted(DEPLOY.rglob("*.json5")), ids=lambda p: str(p.relative_to(DEPLOY)))
def test_deploy_configs_parse(path: Path) -> None:
    zenoh.Config.from_file(str(path))
    cfg = config.build(config.resolve(config_file=str(path), env={}))
    assert cfg.get_json("scouting/multicast/enabled") == "false"
    assert cfg.get_json("transport/link/tx/lease") == "1000"


def test_precedence_cli_over_env_over_file(tmp_path: Path) -> None:
    env = {config.ENV_MODE: "client", config.ENV_CONNECT: "tcp/127.0.0.1:1111"}
    s = config.resolve(config_file=str(DEPLOY / "robot-peer.json5"), env=env)
    assert (s.mode, s.connect) == ("client", ["tcp/127.0.0.1:1111"])
    s = config.resolve(
        config_file=str(DEPLOY / "robot-peer.json5"), mode="peer", connect=["tcp/127.0.0.1:2222"], env=env
    )
    assert (s.mode, s.connect) == ("peer", ["tcp/127.0.0.1:2222"])
    cfg = config.build(s)
    assert "2222" in cfg.get_json("connect/endpoints")
    assert cfg.get_json("mode") == '"peer"'


@pytest.mark.parametrize("backend", ["create2", "odrive"])
def test_the_example_hardware_file_is_valid(backend: str) -> None:
    from subsume.hardware import backend_class
    from subsume.hardware.options import backend_table

    table, source = backend_table(str(DEPLOY / "hardware.toml"), backend, {})
    base = backend_class(backend).from_config(table, source)
    try:
        assert base.fault  # no device here: a fault to show, not an exception
    finally:
        base.close()


def test_a_wrong_hardware_file_exits_2_naming_file_and_entry(tmp_path: Path) -> None:
    import subprocess
    import sys

    bad = tmp_path / "hw.toml"
    bad.write_text('[odrive]\nleft_node = 1\nright_node = "two"\n')
    r = subprocess.run(
        [sys.executable, "-m", "subsume", "adapter", "--backend", "odrive", "--hw-config", str(bad)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2
    assert f"{bad}: odrive.right_node" in r.stderr and "'two' is not an integer" in r.stderr
    r = subprocess.run(
        [sys.executable, "-m", "subsume", "adapter", "--backend", "create2", "--hw", "nonsense"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "--hw" in r.stderr
