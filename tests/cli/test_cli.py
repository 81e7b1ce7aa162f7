import subprocess
import sys

import pytest

from aom_torch.cli.main import COMMANDS, build_parser, main


def test_every_design_command_is_registered():
    assert {"demo", "map", "stairs", "segment", "query", "sim"} <= set(COMMANDS)


@pytest.mark.parametrize("cmd", COMMANDS)
def test_every_command_has_help_that_exits_zero(cmd, capsys):
    with pytest.raises(SystemExit) as info:
        build_parser().parse_args([cmd, "--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert f"aom {cmd}" in out and len(out) > 200


def test_console_script_runs_as_a_module():
    r = subprocess.run([sys.executable, "-m", "aom_torch.cli.main", "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and "aom_torch" in r.stdout


def test_bad_input_is_one_line_on_stderr_with_exit_status_2(tmp_path, capsys):
    rc = main(["map", str(tmp_path / "nope"), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.startswith("aom map: error:") and "\n" not in err
    assert "nope" in err


def test_malformed_config_names_the_key_from_the_command_line(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("mapping:\n  modeling_perod: 3\n")
    rc = main(["map", str(tmp_path), "--out", str(tmp_path / "o"), "--config", str(cfg)])
    err = capsys.readouterr().err
    assert rc == 2 and "mapping.modeling_perod: unknown key" in err
