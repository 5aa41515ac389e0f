"""Bearer tokens scoped to sites, stored as salted scrypt hashes (``docs/phone_bridge.md``).

A token reads ``pbt_<id>_<secret>``: ``id`` (12 hex digits) is public and names the entry,
``secret`` (43 URL-safe characters, 256 random bits) is shown once by ``phone-bridge token add``
and only its scrypt hash is stored. The tokens file (schema ``phone_bridge.tokens/1``)::

    {"schema": "phone_bridge.tokens/1",
     "tokens": [{"id": "3f9a0c1b2d4e", "name": "ios-app", "sites": ["lab"],
                 "created": "2025-01-01T12:00:00Z",
                 "kdf": {"name": "scrypt", "n": 16384, "r": 8, "p": 1, "salt": "<32 hex>"},
                 "hash": "<64 hex>"}]}

Verification costs one scrypt (tens of milliseconds), compared with
:func:`hmac.compare_digest`; a verified token is remembered in memory (as an HMAC under a
per-process random key), so later requests cost microseconds. An unknown ``id`` is refused
without running scrypt.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import logging
import os
import re
import secrets
import stat
import threading
from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError

from rgbw_service.errors import InputError, format_validation_error
from rgbw_service.wire.keys import check_chunk

SCHEMA = "phone_bridge.tokens/1"
PREFIX = "pbt"
log = logging.getLogger(__name__)
_TOKEN = re.compile(r"^pbt_([0-9a-f]{12})_([A-Za-z0-9_\-]{20,200})$")


def _power_of_two(n: int) -> int:
    if n & (n - 1):
        raise ValueError(f"expected a power of two, got {n}")
    return n


def _site(value: str) -> str:
    check_chunk(value, "site")
    return value


class Kdf(BaseModel):
    """scrypt parameters of one hash."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: Literal["scrypt"] = "scrypt"
    n: Annotated[int, Field(ge=2**8, le=2**20), AfterValidator(_power_of_two)] = 2**14
    r: int = Field(default=8, ge=1, le=32)
    p: int = Field(default=1, ge=1, le=16)
    salt: str = Field(pattern=r"^[0-9a-f]{32}$")

    def derive(self, secret: str) -> bytes:
        """The 32-byte scrypt hash of ``secret``."""
        return hashlib.scrypt(
            secret.encode(),
            salt=bytes.fromhex(self.salt),
            n=self.n,
            r=self.r,
            p=self.p,
            maxmem=256 * self.n * self.r + (1 << 20),
            dklen=32,
        )


class TokenEntry(BaseModel):
    """One stored token: who it is for, which sites it may write, and its hash."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    id: str = Field(pattern=r"^[0-9a-f]{12}$")
    name: str = Field(min_length=1, max_length=100)
    sites: tuple[Annotated[str, AfterValidator(_site)], ...] = Field(min_length=1)
    created: str
    kdf: Kdf
    hash: str = Field(pattern=r"^[0-9a-f]{64}$")


class TokenFile(BaseModel):
    """The whole tokens file."""

    model_config = ConfigDict(frozen=True, extra="forbid", populate_by_name=True)

    schema_: Literal["phone_bridge.tokens/1"] = Field(
        default="phone_bridge.tokens/1", alias="schema"
    )
    tokens: tuple[TokenEntry, ...] = ()


def read_token_file(path: Path) -> TokenFile:
    """Read and validate a tokens file; a missing file is an empty one only if ``path`` is new."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(
            f"{path}: no such tokens file (create it with 'phone-bridge token add')"
        ) from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read the tokens file: {exc.strerror}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not valid JSON: {exc.msg} at line {exc.lineno}") from None
    try:
        tf = TokenFile.model_validate(data)
    except ValidationError as exc:
        raise InputError(format_validation_error(exc, source=str(path))) from None
    ids = [t.id for t in tf.tokens]
    if len(set(ids)) != len(ids):
        raise InputError(f"{path}: tokens: an id is listed twice")
    return tf


def write_token_file(path: Path, tf: TokenFile) -> None:
    """Write atomically, readable by the owner only."""
    text = json.dumps(tf.model_dump(mode="json", by_alias=True), indent=2) + "\n"
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    os.fchmod(fd, 0o600)  # a leftover .tmp keeps its mode through O_CREAT, maybe 0644
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(text)
    os.replace(tmp, path)


def new_token(*, name: str, sites: list[str], n: int = 2**14) -> tuple[str, TokenEntry]:
    """A fresh token: its secret text (``pbt_<id>_<secret>``) and the entry that stores its hash.

    Raises
    ------
    InputError
        for an empty name, no site, or a site that is not a key-expression chunk.
    """
    secret = secrets.token_urlsafe(32)
    ident = secrets.token_hex(6)
    try:
        kdf = Kdf(n=n, salt=secrets.token_hex(16))
        entry = TokenEntry(
            id=ident,
            name=name,
            sites=tuple(sites),
            created=datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            kdf=kdf,
            hash=kdf.derive(secret).hex(),
        )
    except ValidationError as exc:
        raise InputError(format_validation_error(exc, source="token")) from None
    return f"{PREFIX}_{ident}_{secret}", entry


def add_token(path: Path, *, name: str, sites: list[str], n: int = 2**14) -> tuple[str, TokenEntry]:
    """Create a token, store its hash in ``path`` (created if missing) and return the secret.

    Raises
    ------
    InputError
        for a bad name or site, a name already in the file, or an unreadable file.
    """
    tf = read_token_file(path) if path.exists() else TokenFile()
    if any(t.name == name for t in tf.tokens):
        raise InputError(f"--name: a token named {name!r} already exists in {path}")
    text, entry = new_token(name=name, sites=sites, n=n)
    write_token_file(path, TokenFile(tokens=(*tf.tokens, entry)))
    return text, entry


def remove_token(path: Path, *, name: str) -> TokenEntry:
    """Remove the token called ``name``; raise InputError when there is none."""
    tf = read_token_file(path)
    keep = tuple(t for t in tf.tokens if t.name != name)
    if len(keep) == len(tf.tokens):
        raise InputError(f"--name: no token named {name!r} in {path}")
    write_token_file(path, TokenFile(tokens=keep))
    return next(t for t in tf.tokens if t.name == name)


class TokenStore:
    """The tokens of a file, for authenticating requests (thread-safe)."""

    def __init__(self, entries: tuple[TokenEntry, ...]) -> None:
        self._by_id = {e.id: e for e in entries}
        self._key = secrets.token_bytes(32)
        self._verified: dict[str, bytes] = {}
        self._lock = threading.Lock()

    @classmethod
    def load(cls, path: Path) -> TokenStore:
        """The tokens of ``path``, checking its permissions first.

        Raises
        ------
        InputError
            for a file that group or others may write (they could add a token of their own),
            or a bad file. A file they may only read is served with a warning: it holds hashes
            and names, not secrets, but should be 0600 as ``token add`` writes it.
        """
        try:
            mode = stat.S_IMODE(path.stat().st_mode)
        except OSError:
            mode = 0  # missing or unreadable: read_token_file says which
        if mode & 0o022:
            raise InputError(
                f"{path}: the tokens file may be written by group or others (mode {mode:04o}), "
                f"who could add a token of their own: expected 0600, run 'chmod 600 {path}'"
            )
        tf = read_token_file(path)
        if mode & 0o044:
            log.warning(
                "%s: the tokens file may be read by group or others (mode %04o); expected 0600",
                path,
                mode,
            )
        return cls(tf.tokens)

    def __len__(self) -> int:
        return len(self._by_id)

    @staticmethod
    def parse(token: str) -> tuple[str, str] | None:
        """``(id, secret)`` of a well-formed token, else None."""
        m = _TOKEN.match(token)
        return None if m is None else (m.group(1), m.group(2))

    def entry(self, ident: str) -> TokenEntry | None:
        return self._by_id.get(ident)

    def _mac(self, ident: str, secret: str) -> bytes:
        return hmac.new(self._key, f"{ident}:{secret}".encode(), hashlib.sha256).digest()

    def is_cached(self, entry: TokenEntry, secret: str) -> bool:
        """Whether this secret was verified before (fast, constant-time compare)."""
        with self._lock:
            known = self._verified.get(entry.id)
        return known is not None and hmac.compare_digest(known, self._mac(entry.id, secret))

    def verify(self, entry: TokenEntry, secret: str) -> bool:
        """Check ``secret`` against the stored hash (slow: one scrypt) and remember success."""
        ok = hmac.compare_digest(entry.kdf.derive(secret), bytes.fromhex(entry.hash))
        if ok:
            with self._lock:
                self._verified[entry.id] = self._mac(entry.id, secret)
        return ok
