"""The exception tree of rgbw. Every error a user can cause derives from :class:`RgbwError`.

- :class:`SiteError`: a site file that is missing, malformed or impossible.
- :class:`RecordingError`: a recording that cannot be read or written; a malformed record names
  its index and the reason.
- :class:`PayloadError`: a wire payload that does not follow the documented layout.
- :class:`ModelError`: a fitted model file that is malformed, of another version, or fitted for
  another site.
- :class:`InputError`: any other bad argument given to a public function (wrong shapes, units).
"""

from __future__ import annotations

from pydantic import ValidationError


class RgbwError(Exception):
    """Base class of all errors raised by rgbw for bad input."""


class SiteError(RgbwError, ValueError):
    """A site file is missing, malformed, or describes an impossible site."""


class RecordingError(RgbwError, ValueError):
    """A recording cannot be read or written."""


class PayloadError(RgbwError, ValueError):
    """A wire payload does not follow the documented layout."""


class ModelError(RgbwError, ValueError):
    """A fitted model file is malformed, of another version, or for another site."""


class InputError(RgbwError, ValueError):
    """A public function was called with bad input."""


def format_validation_error(exc: ValidationError, *, source: str) -> str:
    """One line per problem: ``source: path.to.field: reason (got VALUE)``."""
    lines = []
    for err in exc.errors(include_url=False):
        path = ".".join(str(p) for p in err["loc"]) or "(root)"
        msg = err["msg"]
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, ") :]
        got = err.get("input")
        shown = repr(got)
        if len(shown) > 60:
            shown = shown[:57] + "..."
        if err["type"] == "missing":
            lines.append(f"{source}: {path}: field required")
        elif err["type"] == "extra_forbidden":
            lines.append(f"{source}: {path}: unknown field")
        else:
            lines.append(f"{source}: {path}: {msg} (got {shown})")
    return "\n".join(lines)


def error_lines(prog: str, exc: BaseException) -> list[str]:
    """What a command prints for a user error: ``prog: error: …``, one line per problem (an
    error that lists several problems has one line each, every one prefixed)."""
    return [f"{prog}: error: {line}" for line in str(exc).splitlines() or [""]]
