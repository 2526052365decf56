"""The one console script: `f2f --help`, every subcommand's --help, clear errors."""

import subprocess
import sys

import pytest

from bench.cli import COMMANDS, main


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "bench.cli", *args],
        check=False, capture_output=True, text=True, timeout=120,
    )


def test_top_help_lists_every_command(capsys):
    assert main([]) == 0
    out = capsys.readouterr().out
    for name in COMMANDS:
        assert name in out


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_subcommand_help(name, capsys):
    with pytest.raises(SystemExit) as e:
        main([name, "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert f"f2f {name}" in out


def test_unknown_command_is_rejected():
    p = run("nope")
    assert p.returncode == 2 and "invalid choice" in p.stderr


def test_project_error_is_one_line_not_a_traceback(tmp_path):
    garbage = tmp_path / "garbage.h5"
    garbage.write_bytes(b"not an hdf5 file at all")
    p = run("validate", str(garbage))
    assert p.returncode != 0
    assert "Traceback" not in p.stderr
    assert "garbage.h5" in (p.stderr + p.stdout)


def test_unknown_benchmark_lists_the_available(capsys):
    assert main(["bench", "nope"]) == 2
    err = capsys.readouterr().err
    assert "unknown benchmark 'nope'" in err and "table1" in err
