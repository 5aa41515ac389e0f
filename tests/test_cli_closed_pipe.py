"""A command whose stdout reader goes away (``rgbw … | head``) ends quietly with exit 141, as
one killed by SIGPIPE would; it used to print ``error: Broken pipe`` (or an ``Exception
ignored`` trace at exit) and exit 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from rgbw_service.site.default import default_site


@pytest.mark.parametrize("program", ["rgbw", "phone-bridge"])
def test_a_closed_stdout_ends_the_command_quietly(tmp_path: Path, program: str) -> None:
    site = tmp_path / "site.json"
    site.write_text(default_site().to_json())
    argv = (
        [sys.executable, "-m", "rgbw_service.cli.main", "site", "show", str(site)]
        if program == "rgbw"
        else [sys.executable, "-m", "phone_bridge.cli", "openapi"]
    )
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    proc.stdout.close()  # before the command has written anything (it takes ~1 s to start)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 141, err
    assert err == ""
