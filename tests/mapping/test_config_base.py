"""The one configuration loader: error format, untrusted files, bounded messages."""

from __future__ import annotations

import os

import pytest

from offroad.envs.scenario import load_scenario
from offroad.mapping.config import MapperConfig
from offroad.mapping.config_base import MAX_VALUE_CHARS, read_yaml, short_repr
from offroad.mapping.costmap import load_map_server
from offroad.planning.config import PlanningConfig
from offroad.sim.config import WorldConfig

LOADERS = {
    "world": WorldConfig.from_yaml,
    "mapper": MapperConfig.from_yaml,
    "planning": PlanningConfig.from_yaml,
    "scenario": load_scenario,
    "map": load_map_server,
}


@pytest.mark.parametrize(
    ("loader", "text", "key"),
    [
        ("world", "terrain:\n  size: -3\n", "terrain.size"),
        ("mapper", "occupancy:\n  p_hit: 2.0\n", "occupancy.p_hit"),
        ("planning", "driver:\n  goal_tolerance: -1\n", "driver.goal_tolerance"),
        ("scenario", "mission: {start: [0, 0, 0], goal: [1, 1]}\nslow: maybe\n", "slow"),
    ],
)
def test_one_error_format_file_key_message_value(tmp_path, loader, text, key):
    path = tmp_path / "c.yaml"
    path.write_text(text)
    with pytest.raises(ValueError) as info:
        LOADERS[loader](path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: {key}: "), msg
    assert "(got " in msg
    assert "\n" not in msg


@pytest.mark.parametrize("loader", sorted(LOADERS))
def test_a_yaml_alias_bomb_gives_a_short_message(tmp_path, loader):
    # nine levels of nine aliases: 9**9 (387 million) leaves if it were expanded
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x]"]
    for k in range(1, 10):
        refs = ", ".join([f"*a{k - 1}"] * 9)
        lines.append(f"a{k}: &a{k} [{refs}]")
    bomb = "\n".join(lines) + "\n"
    path = tmp_path / "bomb.yaml"
    # as an unknown key and as the value of a real one
    for text in (
        bomb,
        bomb.replace("a9: &a9", "seed: &a9"),
        bomb.replace("a9: &a9", "resolution: &a9"),
        bomb.replace("a9: &a9", "occupancy: &a9"),
    ):
        path.write_text(text)
        with pytest.raises(ValueError) as info:
            LOADERS[loader](path)
        assert len(str(info.value)) < 4000


def test_long_values_are_cut():
    text = short_repr("y" * 10_000)
    assert len(text) <= MAX_VALUE_CHARS
    assert short_repr([list(range(1000))] * 1000).__len__() <= MAX_VALUE_CHARS


def test_malformed_yaml_names_line_and_never_quotes_the_file(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("secret_token_123: [1, 2\n")
    with pytest.raises(ValueError) as info:
        WorldConfig.from_yaml(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: cannot read world config: not valid YAML at line")
    assert "secret_token_123" not in msg


def test_non_regular_and_oversized_files_are_refused_unread(tmp_path):
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)  # opening it for reading would block forever
    with pytest.raises(ValueError, match="not a regular file"):
        read_yaml(fifo)
    with pytest.raises(ValueError, match="not a regular file"):
        WorldConfig.from_yaml(tmp_path)
    big = tmp_path / "big.yaml"
    with open(big, "wb") as f:
        f.truncate(64 * 1024 * 1024)
    with pytest.raises(ValueError, match="at most"):
        MapperConfig.from_yaml(big)
    with pytest.raises(FileNotFoundError, match="no such"):
        PlanningConfig.from_yaml(tmp_path / "missing.yaml")


def test_empty_file_gives_defaults_and_non_mapping_is_an_error(tmp_path):
    path = tmp_path / "empty.yaml"
    path.write_text("")
    assert MapperConfig.from_yaml(path) == MapperConfig()
    path.write_text("- 1\n")
    with pytest.raises(ValueError, match=r"empty\.yaml: a planning config must be a mapping"):
        PlanningConfig.from_yaml(path)
