"""Statuses of the C API and the exceptions that carry them.

Every failing call of the library returns an ``RtaStatus`` and leaves a message for
``rta_last_error``. The bindings turn that pair into an exception of the class matching the
status; all of them derive from :class:`RtaError`. Each class also derives from the closest
built-in exception (``ValueError``, ``RuntimeError``, ...) so that generic handlers work too.
"""

from __future__ import annotations

import enum
from typing import Any, Optional, Tuple, Type

__all__ = [
    "Status",
    "RtaError",
    "InvalidArgument",
    "InvalidOperation",
    "OutOfMemory",
    "UnknownId",
    "Internal",
    "error_for_status",
]


class Status(enum.IntEnum):
    """``RtaStatus`` of include/rtanim.h."""

    OK = 0
    ERROR_INVALID_ARGUMENT = 1
    ERROR_INVALID_OPERATION = 2
    ERROR_OUT_OF_MEMORY = 3
    ERROR_UNKNOWN_ID = 4
    ERROR_INTERNAL = 5


class RtaError(Exception):
    """A call into librtanim failed (or was refused before the call, see ``call``).

    Attributes:
        status: the :class:`Status` (an int) the library returned, or that the library would
            return for the same mistake when the bindings caught it first; ``None`` when the
            library reports no status (``rta_context_new`` returning NULL).
        message: the library's ``rta_last_error`` text (or the bindings' own explanation).
        call: name of the C function that failed, e.g. ``"rta_push_triangles"``; ``None`` when
            the bindings refused the arguments before calling the library.
    """

    default_status: Optional[Status] = None

    def __init__(self, message: str, status: Optional[int] = None, call: Optional[str] = None):
        if status is None:
            status = self.default_status
        self.message = message
        self.status = Status(status) if status is not None and status in _BY_VALUE else status
        self.call = call
        super().__init__(message)

    def __str__(self) -> str:
        where = f"{self.call}: " if self.call else ""
        what = self.status.name if isinstance(self.status, Status) else self.status
        tail = f" [{what}]" if what is not None else ""
        return f"{where}{self.message or '(no message)'}{tail}"

    def __reduce__(self) -> Tuple[Type[RtaError], Tuple[Any, ...]]:
        return (type(self), (self.message, self.status, self.call))


class InvalidArgument(RtaError, ValueError):
    """``RTA_ERROR_INVALID_ARGUMENT``: a bad value, array shape, id kind or flag."""

    default_status = Status.ERROR_INVALID_ARGUMENT


class InvalidOperation(RtaError, RuntimeError):
    """``RTA_ERROR_INVALID_OPERATION``: the call is not allowed in the current state
    (pushing outside an object, updating a static object, popping an empty stack, a closed
    context...)."""

    default_status = Status.ERROR_INVALID_OPERATION


class OutOfMemory(RtaError, MemoryError):
    """``RTA_ERROR_OUT_OF_MEMORY``: an allocation failed or ids are exhausted."""

    default_status = Status.ERROR_OUT_OF_MEMORY


class UnknownId(RtaError, LookupError):
    """``RTA_ERROR_UNKNOWN_ID``: no such object or instance (never created, or deleted)."""

    default_status = Status.ERROR_UNKNOWN_ID


class Internal(RtaError):
    """``RTA_ERROR_INTERNAL``: a bug inside the library (a caught panic). Please report it."""

    default_status = Status.ERROR_INTERNAL


_BY_VALUE = {int(s) for s in Status}

_CLASSES = {
    Status.ERROR_INVALID_ARGUMENT: InvalidArgument,
    Status.ERROR_INVALID_OPERATION: InvalidOperation,
    Status.ERROR_OUT_OF_MEMORY: OutOfMemory,
    Status.ERROR_UNKNOWN_ID: UnknownId,
    Status.ERROR_INTERNAL: Internal,
}


def error_for_status(status: int, message: str, call: Optional[str] = None) -> RtaError:
    """The exception for a non-OK ``status``; unknown statuses give a plain :class:`RtaError`."""
    cls = _CLASSES.get(Status(status), RtaError) if status in _BY_VALUE else RtaError
    return cls(message, status, call)
