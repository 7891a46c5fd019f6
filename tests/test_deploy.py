"""The deployment configs in deploy/ are valid Zenoh configurations, and the builder reads them."""

from __future__ import annotations

from pathlib import Path

import pytest
import zenoh

from subsume.bus import config

DEPLOY = Path(__file__).resolve().parent.parent / "deploy"


@pytest.mark.parametrize("path", sorted(DEPLOY.glob("*.json5")), ids=lambda p: p.name)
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
