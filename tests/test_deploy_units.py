"""The systemd units in ``deploy/systemd`` start our programs with flags they accept.

Each unit's ExecStart is parsed by the program's own argument parser (a renamed flag would
otherwise only show on a venue's server, as a unit that restarts every 5 s), and, where
``systemd-analyze`` exists, the units pass ``systemd-analyze verify`` with the binaries pointed
at this environment's.
"""

from __future__ import annotations

import configparser
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from phone_bridge.cli import build_parser as bridge_parser
from rgbw_service.cli.main import build_parser as rgbw_parser
from rgbw_service.cli.serve import build_parser as serve_parser

UNITS = Path(__file__).resolve().parent.parent / "deploy" / "systemd"
PREFIX = "/opt/rgbw/bin/"
PARSERS = {"rgbw": rgbw_parser, "rgbw-serve": serve_parser, "phone-bridge": bridge_parser}
FILES = sorted(UNITS.glob("*.service"))


def _unit(path: Path) -> configparser.ConfigParser:
    cp = configparser.ConfigParser(interpolation=None, strict=False)
    cp.optionxform = str  # type: ignore[assignment,method-assign]  # keys are case-sensitive
    cp.read_string(path.read_text(encoding="utf-8"))
    return cp


def test_every_program_has_a_unit() -> None:
    programs = {shlex.split(_unit(f)["Service"]["ExecStart"])[0] for f in FILES}
    assert programs == {PREFIX + p for p in PARSERS}
    assert {f.name for f in FILES} >= {"rgbw-serve.service", "phone-bridge.service"}


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_exec_start_is_accepted_by_the_program(path: Path) -> None:
    service = _unit(path)["Service"]
    line = service["ExecStart"]
    # systemd's specifiers and the environment file's variable, as systemd would fill them
    line = line.replace("%i", "cam0").replace("%d", "/run/credentials/x")
    line = line.replace("${RGBW_SOURCE}", "rtsp://camera/stream")
    argv = shlex.split(line)
    assert argv[0].startswith(PREFIX)
    parser = PARSERS[argv[0].removeprefix(PREFIX)]()
    ns = parser.parse_args(argv[1:])  # exits (SystemExit) on a flag the program lacks
    assert getattr(ns, "func", None) is not None or argv[0].endswith("rgbw-serve")
    assert service["Restart"] == "on-failure"
    if "--tokens" in argv:  # a 0600 file: read through a credential, not by path
        assert "LoadCredential" in service
        assert argv[argv.index("--tokens") + 1].startswith("/run/credentials/")


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="needs systemd-analyze")
def test_units_pass_systemd_analyze_verify(tmp_path: Path) -> None:
    bindir = Path(sys.executable).parent
    for f in FILES:
        name = f.name.replace("@.service", "@cam0.service")
        text = f.read_text(encoding="utf-8").replace(PREFIX, f"{bindir}/")
        (tmp_path / name).write_text(text, encoding="utf-8")
    out = subprocess.run(
        ["systemd-analyze", "verify", *sorted(str(p) for p in tmp_path.iterdir())],
        capture_output=True,
        text=True,
        check=False,
    )
    # verify warns (and still exits 0) on an unknown key or a misspelt section
    assert out.returncode == 0 and out.stderr.strip() == "" and out.stdout.strip() == "", (
        out.stderr + out.stdout
    )
