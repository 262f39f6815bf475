"""The glideback command: version and help, from the installed console script."""

import shutil
import subprocess

import pytest

from testbed.cli import main


def test_version_and_help(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.startswith("glideback 0.")
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "glide" in capsys.readouterr().out


@pytest.mark.skipif(shutil.which("glideback") is None, reason="console script not installed")
def test_console_script_is_installed():
    out = subprocess.run(["glideback", "--version"], capture_output=True, text=True, check=True).stdout
    assert out.startswith("glideback ")


def test_scenario_keys_lists_every_key_with_its_default_and_meaning(capsys):
    """`glideback scenario-keys` is the reference for scenario files: every section and key
    of the schema, with its default (or the rule it follows) and its meaning."""
    from testbed.scenario import SCHEMA

    assert main(["scenario-keys"]) == 0
    out = capsys.readouterr().out
    for section, keys in SCHEMA.items():
        assert (f"[{section}]" if section else "(top level)") in out
        for key, spec in keys.items():
            line = next(line for line in out.splitlines() if line.startswith(f"  {key} = "))
            assert ("depends on other keys" in line) == (spec.default is None), line
            assert spec.doc in out
    assert "  max_sink_fps = 20.0  (float in [0, 100])" in out
    assert "  formulation = 'reach-avoid'  (str, one of 'reach-avoid', 'paper')" in out


def test_fly_and_envelope_write_beside_the_campaigns_default_folder(tmp_path, monkeypatch):
    """`glideback fly` and `glideback envelope` run first must leave the campaign's default
    folder runs/<name> free: a campaign refuses a folder that holds anything but itself
    (before stop 33 both wrote into it, and the README's main command then refused)."""
    from pathlib import Path

    from testbed import campaign, envelope_cli, flyrun

    monkeypatch.chdir(tmp_path)
    for folder in (flyrun.default_out("quickstart", 0), envelope_cli.default_out("quickstart")):
        folder.mkdir(parents=True)
        (folder / "written.txt").write_text("x")
    assert campaign._check_out_dir(Path("runs") / "quickstart", "quickstart.toml", "0" * 64, False, 1) is None
