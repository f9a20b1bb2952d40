"""The CLI says what went wrong in one line, before any work, with exit code 2."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from offroad.envs import cli
from offroad.envs.cli import main


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert err, "no error printed"
    assert err[-1].startswith(("offroad: error: ", "offroad ")), err
    return err[-1]


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "--episodes", "0"],
        ["run", "--episodes", "-1"],
        ["eval", "--model", "m.zip", "--episodes", "0"],
        ["demo", "--max-steps", "0"],
        ["train", "--timesteps", "0"],
        ["train", "--n-envs", "0"],
        ["scenario", "run-all", "--jobs", "0"],
        ["demo", "--seed", "-3"],
        ["run", "--episodes", "two"],
    ],
)
def test_counts_must_be_positive(argv, capsys):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    assert "must be" in _one_error_line(capsys)


def test_out_is_checked_before_any_work(tmp_path, capsys, monkeypatch):
    ran = []
    monkeypatch.setattr(cli, "_cmd_run", lambda args: ran.append(args) or 0)
    a_file = tmp_path / "table.md"
    a_file.write_text("x")
    for out in (a_file, a_file / "sub"):
        assert main(["run", "--out", str(out)]) == 2
        assert str(out) in _one_error_line(capsys)
    assert ran == [] and a_file.read_text() == "x"


def test_config_directory_and_deep_yaml_are_one_line(tmp_path, capsys):
    assert main(["demo", "--config", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "not a regular file" in _one_error_line(capsys)
    deep = tmp_path / "deep.yaml"
    deep.write_text("terrain: " + "[" * 20000 + "]" * 20000 + "\n")
    assert main(["run", "--config", str(deep), "--out", str(tmp_path / "o")]) == 2
    assert "nested too deeply" in _one_error_line(capsys)


def test_any_error_is_one_line_and_debug_shows_it(tmp_path, capsys, monkeypatch):
    def broken(args):
        raise TypeError("an internal\nproblem")

    monkeypatch.setattr(cli, "_cmd_run", broken)
    monkeypatch.setattr(cli, "_compiles_here", lambda args: False)
    argv = ["run", "--out", str(tmp_path)]
    assert main(argv) == 2
    line = _one_error_line(capsys)
    assert line == "offroad: error: TypeError: an internal problem (--debug shows the traceback)"
    with pytest.raises(TypeError):
        main(["--debug", *argv])
    with pytest.raises(TypeError):
        main([*argv, "--debug"])
    monkeypatch.setattr(cli, "_cmd_run", lambda args: (tmp_path / "missing" / "x").read_bytes())
    assert main(argv) == 2
    assert "No such file or directory" in _one_error_line(capsys)


@settings(max_examples=40, deadline=None)
@given(
    command=st.sampled_from(["run", "demo", "eval", "train"]),
    option=st.sampled_from(["--episodes", "--max-steps", "--timesteps", "--n-envs", "--seed"]),
    value=st.one_of(st.integers(-(10**6), 10**6).map(str), st.text(max_size=12)),
)
def test_fuzzed_arguments_never_escape_as_tracebacks(tmp_path_factory, command, option, value):
    missing = tmp_path_factory.mktemp("cfg") / "missing.yaml"  # stops before any work
    argv = [command, option, value, "--config", str(missing)]
    if command == "eval":
        argv += ["--model", "m.zip"]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse: usage and one error line
        code = exc.code
    assert code == 2


@pytest.mark.parametrize("name", ["../../escape", "/tmp/abs", "a/b", "..", ".hidden", "x" * 200])
def test_names_from_files_never_become_paths(tmp_path, name):
    import yaml

    from offroad.envs.scenario import load_scenario
    from offroad.mapping.atomic import output_path

    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({"name": name, "mission": {"start": [0, 0, 0], "goal": [5, 0]}}))
    with pytest.raises(ValueError, match=r"s\.yaml: name: .*plain file name"):
        load_scenario(path)
    with pytest.raises(ValueError, match="plain file name"):
        output_path(tmp_path, name)
    assert (
        output_path(tmp_path, "bush_corridor-astar.json") == tmp_path / "bush_corridor-astar.json"
    )
