"""The phone bridge as a real process on loopback, for the tests that need one."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from rgbw_service.site.default import default_site
from rgbw_service.transport import free_port


def serve_argv(tmp_path: Path, port: int, *extra: str) -> list[str]:
    """The command line of ``phone-bridge serve`` on 127.0.0.1:``port`` with a site file and a
    tokens file (one token for site ``lab``) written into ``tmp_path``; Zenoh on loopback."""
    site = tmp_path / "site.json"
    site.write_text(default_site().to_json())
    tokens = tmp_path / "tokens.json"
    subprocess.run(
        [sys.executable, "-m", "phone_bridge.cli", "token", "add", "--tokens", str(tokens),
         "--name", "t", "--site", "lab"],
        check=True, capture_output=True,
    )  # fmt: skip
    return [
        sys.executable, "-m", "phone_bridge.cli", "serve", "--site", str(site), "--tokens",
        str(tokens), "--host", "127.0.0.1", "--port", str(port), *extra,
        "--no-multicast-scouting", "--listen", f"tcp/127.0.0.1:{free_port()}",
    ]  # fmt: skip
