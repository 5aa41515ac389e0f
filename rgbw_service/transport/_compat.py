"""Small shims over zenoh-python's type stubs."""

from __future__ import annotations

from typing import Any, cast


def undeclare(entity: object) -> None:
    """Undeclare a Zenoh entity (publisher, queryable, token); the stubs leave it untyped."""
    cast(Any, entity).undeclare()
