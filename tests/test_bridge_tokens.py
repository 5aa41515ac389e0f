"""Tokens: the file format, hashing, the CLI, and the bridge's verification cache."""

from __future__ import annotations

import json
import stat
from pathlib import Path

import pytest

from phone_bridge.cli import main
from phone_bridge.tokens import Kdf, TokenStore, add_token, read_token_file, remove_token
from rgbw_service.errors import InputError


def test_token_add_prints_the_secret_once_and_stores_only_its_hash(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "tokens.json"
    assert main(["token", "add", "--tokens", str(path), "--name", "ios", "--site", "lab"]) == 0
    out, errtext = capsys.readouterr()
    secret = out.strip()
    assert secret.startswith("pbt_") and "shown only now" in errtext
    text = path.read_text()
    assert secret.split("_", 2)[2] not in text
    data = json.loads(text)
    assert data["schema"] == "phone_bridge.tokens/1"
    (entry,) = data["tokens"]
    assert entry["name"] == "ios" and entry["sites"] == ["lab"]
    assert entry["kdf"]["name"] == "scrypt" and len(entry["hash"]) == 64
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    store = TokenStore.load(path)
    ident, secret_part = TokenStore.parse(secret) or ("", "")
    e = store.entry(ident)
    assert e is not None and store.verify(e, secret_part)
    assert not store.verify(e, secret_part[:-1] + ("A" if secret_part[-1] != "A" else "B"))

    assert main(["token", "list", "--tokens", str(path)]) == 0
    assert secret_part not in capsys.readouterr().out


def test_names_are_unique_and_removal_revokes(tmp_path: Path) -> None:
    path = tmp_path / "t.json"
    add_token(path, name="a", sites=["lab"], n=256)
    add_token(path, name="b", sites=["lab", "hall"], n=256)
    with pytest.raises(InputError, match="already exists"):
        add_token(path, name="a", sites=["lab"], n=256)
    remove_token(path, name="a")
    assert [t.name for t in read_token_file(path).tokens] == ["b"]
    with pytest.raises(InputError, match="no token named 'a'"):
        remove_token(path, name="a")


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("{", "not valid JSON"),
        ('{"schema": "other/1", "tokens": []}', "schema"),
        ('{"schema": "phone_bridge.tokens/1", "tokens": [{"id": "x"}]}', "tokens.0.id"),
    ],
)
def test_bad_token_files_are_refused_with_the_field(
    tmp_path: Path, content: str, message: str
) -> None:
    path = tmp_path / "t.json"
    path.write_text(content)
    with pytest.raises(InputError, match=message):
        read_token_file(path)


def test_bad_site_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"sites\.0"):
        add_token(tmp_path / "t.json", name="a", sites=["no/slash"], n=256)


def test_verified_tokens_are_cached(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    secret, entry = add_token(tmp_path / "t.json", name="a", sites=["lab"], n=256)
    store = TokenStore((entry,))
    calls = []
    real = Kdf.derive

    def counting(self: Kdf, s: str) -> bytes:
        calls.append(s)
        return real(self, s)

    monkeypatch.setattr(Kdf, "derive", counting)
    _, part = TokenStore.parse(secret) or ("", "")
    assert not store.is_cached(entry, part)
    assert store.verify(entry, part)
    assert store.is_cached(entry, part)
    assert not store.is_cached(entry, part + "x")
    assert len(calls) == 1


def test_kdf_n_must_be_a_power_of_two() -> None:
    with pytest.raises(ValueError, match="power of two"):
        Kdf(n=1000, salt="0" * 32)


def test_serve_options_need_both_tls_files(tmp_path: Path) -> None:
    from phone_bridge.server import ServeOptions

    cert = tmp_path / "c.pem"
    cert.write_text("x")
    with pytest.raises(InputError, match="give both"):
        ServeOptions(tls_cert=cert)
    with pytest.raises(InputError, match="no such file"):
        ServeOptions(tls_cert=cert, tls_key=tmp_path / "missing.pem")


def test_serve_refuses_a_missing_tokens_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    site = tmp_path / "site.json"
    from rgbw_service.site.default import default_site

    site.write_text(default_site().to_json())
    argv = [
        "serve",
        "--site",
        str(site),
        "--tokens",
        str(tmp_path / "none.json"),
        "--no-multicast-scouting",
    ]
    assert main(argv) == 2
    assert "no such tokens file" in capsys.readouterr().err
