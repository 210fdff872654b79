"""tools/allegro_tools/deploy/README.md stays a complete configuration reference."""

import re
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
README = (REPO / "tools/allegro_tools/deploy/README.md").read_text()


def keys(table: dict, prefix: str = "") -> list[str]:
    out = []
    for k, v in table.items():
        if isinstance(v, dict):
            out += keys(v, f"{prefix}{k}.")
        else:
            out.append(f"{prefix}{k}")
    return out


def test_every_firmware_config_key_is_documented():
    config = tomllib.loads((REPO / "firmware/config/allegro_v4_right.toml").read_text())
    missing = [k for k in keys(config) if k != "format" and f"`{k}`" not in README]
    assert missing == [], f"add to the configuration reference in tools/allegro_tools/deploy/README.md: {missing}"


def test_every_deployment_config_key_is_documented():
    for name in ("recorder.toml", "planner.toml"):
        table = tomllib.loads((REPO / "tools/allegro_tools/deploy/config" / name).read_text())
        for k in keys(table):
            assert f"`{k.split('.')[-1]}`" in README, (name, k)
    env = (REPO / "tools/allegro_tools/deploy/config/can.env").read_text()
    for k in re.findall(r"^([A-Z_]+)=", env, re.M):
        assert f"`{k}`" in README, k
