"""``NAME=VALUE`` overrides of the ``temporal`` parameters (``--param``), checked by name,
type and range."""

from __future__ import annotations

import dataclasses
from collections.abc import Collection, Sequence
from typing import Any

from rgbw_service.errors import InputError
from rgbw_service.track.identity.params import TemporalParams


def split_override(
    flag: str, item: str, names: Collection[str], seen: Collection[str] = ()
) -> tuple[str, str]:
    """``NAME=VALUE`` → (NAME, VALUE text), NAME one of ``names`` and not among ``seen`` (the
    names already given: a second value would silently replace the first); the error names
    ``flag``."""
    name, sep, text = item.partition("=")
    name = name.strip()
    if not sep or name not in names:
        raise InputError(
            f"{flag}: expected NAME=VALUE with NAME one of {', '.join(sorted(names))}, got {item!r}"
        )
    if name in seen:
        raise InputError(f"{flag} {name}: given twice (expected one value), got {item!r} again")
    return name, text


def with_overrides(params: TemporalParams, items: Sequence[str]) -> TemporalParams:
    """``params`` with ``NAME=VALUE`` overrides (``--param``), each checked by name, type and
    range (``TemporalParams``)."""
    fields = {f.name: f for f in dataclasses.fields(TemporalParams)}
    changes: dict[str, Any] = {}
    for item in items:
        name, text = split_override("--param", item, fields, changes)
        if "tuple" in str(fields[name].type):  # confidence_calibration: none or w0,w1,w2
            changes[name] = _triple(name, text)
            continue
        kind = int if fields[name].type in ("int", int) else float  # the declared type
        try:
            changes[name] = kind(text)
        except ValueError:
            raise InputError(
                f"--param {name}: expected {'an integer' if kind is int else 'a number'}, "
                f"got {text!r}"
            ) from None
    try:
        return dataclasses.replace(params, **changes)
    except InputError as e:  # TemporalParams names the field
        raise InputError(f"--param {e}") from None


def _triple(name: str, text: str) -> tuple[float, float, float] | None:
    """``none`` or ``w0,w1,w2`` as the value of a tuple parameter."""
    if text.strip().lower() == "none":
        return None
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3:
        raise InputError(f"--param {name}: expected none or three numbers w0,w1,w2, got {text!r}")
    return (values[0], values[1], values[2])
