"""Small shims over zenoh-python's type stubs."""

from __future__ import annotations

from typing import Any, cast


def undeclare(entity: object) -> None:
    """Undeclare a Zenoh entity (publisher, queryable, token); the stubs leave it untyped."""
    cast(Any, entity).undeclare()


def is_matching(publisher: object) -> bool:
    """Whether a subscriber matches a Zenoh publisher now.

    The stubs type ``matching_status`` as bool; it is a ``MatchingStatus`` (always truthy), whose
    ``matching`` attribute is the answer.
    """
    return bool(cast(Any, publisher).matching_status.matching)
