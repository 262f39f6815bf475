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
