"""Input checks shared by the public API.

Every check raises :class:`FieldError`, a :class:`ValueError` whose message names the field,
shows the offending value and says what was expected, so that a user can fix the call without
reading the source, and which carries the field's name as data (``exc.field``) so that a caller
(a config reader) can point at the key that holds it without parsing the message.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "FieldError",
    "as_finite_array",
    "check_int",
    "check_number",
    "check_path",
    "show",
]


def show(value: Any) -> str:
    """``repr`` of a user-given value for a message: NumPy scalars as Python ones (never
    ``np.float64(...)``), at most 80 characters."""
    if isinstance(value, np.generic):
        value = value.item()
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


_show = show


class FieldError(ValueError):
    """A ValueError about one named input field; the field's name is data.

    Parameters
    ----------
    field : str
        The field as the caller knows it: a constructor argument (``"speed"``), possibly with
        an index (``"spans[1]"``, ``"ratios[0]"``).
    message : str
        The whole message (it names the field itself); ``str(exc)`` is this message.

    Attributes
    ----------
    field : str
        As given.
    message : str
        As given.
    """

    def __init__(self, field: str, message: str) -> None:
        if not isinstance(field, str) or not field:
            raise TypeError(f"field must be a non-empty str, got {field!r}")
        super().__init__(message)
        self.field = field
        self.message = str(message)

    @property
    def root(self) -> str:
        """The field without its index: ``"spans"`` for ``"spans[1]"``."""
        return self.field.split("[", 1)[0]

    def __reduce__(self) -> tuple[Any, ...]:  # picklable across process pools
        return (type(self), (self.field, self.message))


def check_number(
    name: str,
    value: Any,
    *,
    positive: bool = False,
    nonnegative: bool = False,
    nonzero: bool = False,
    field: str | None = None,
) -> float:
    """Return ``value`` as a finite float or raise a :class:`FieldError` naming ``name``.

    Parameters
    ----------
    name : str
        Field name used in the message.
    value : Any
        Candidate value; bools are rejected.
    positive, nonnegative, nonzero : bool
        Extra constraints.
    field : str, optional
        The :attr:`FieldError.field` of the error (default ``name``), for a message name that
        is not the caller's field name (``"damping ratios[0]"`` of field ``"ratios[0]"``).

    Raises
    ------
    FieldError
        Naming ``name`` in the message and carrying ``field``.
    """
    fld = name if field is None else field
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise FieldError(fld, f"{name} must be a real number, got {_show(value)}")
    out = float(value)
    if not np.isfinite(out):
        raise FieldError(fld, f"{name} must be finite, got {out!r}")
    if positive and out <= 0.0:
        raise FieldError(fld, f"{name} must be > 0, got {out!r}")
    if nonnegative and out < 0.0:
        raise FieldError(fld, f"{name} must be >= 0, got {out!r}")
    if nonzero and out == 0.0:
        raise FieldError(fld, f"{name} must be non-zero, got {out!r}")
    return out


def check_int(
    name: str, value: Any, *, minimum: int | None = None, field: str | None = None
) -> int:
    """Return ``value`` as an int (no bools, no non-integral floats) with an optional minimum.

    Raises :class:`FieldError` (field ``field``, default ``name``) naming ``name``.
    """
    fld = name if field is None else field
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise FieldError(fld, f"{name} must be an integer, got {_show(value)}")
    out = int(value)
    if minimum is not None and out < minimum:
        raise FieldError(fld, f"{name} must be >= {minimum}, got {out}")
    return out


def as_finite_array(
    name: str,
    value: Any,
    *,
    ndim: int | None = None,
    shape: Sequence[int | None] | None = None,
    positive: bool = False,
    nonnegative: bool = False,
    field: str | None = None,
) -> NDArray[np.float64]:
    """Convert ``value`` to a float64 array and check finiteness, shape and sign.

    ``shape`` may contain ``None`` for a free axis. Raises :class:`FieldError` (field
    ``field``, default ``name``) naming ``name``.
    """
    fld = name if field is None else field
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise FieldError(
            fld, f"{name} must be an array of real numbers, got {_show(value)}"
        ) from exc
    if ndim is not None and arr.ndim != ndim:
        raise FieldError(fld, f"{name} must have {ndim} dimension(s), got shape {arr.shape}")
    if shape is not None:
        ok = arr.ndim == len(shape) and all(
            want is None or have == want for have, want in zip(arr.shape, shape, strict=True)
        )
        if not ok:
            want_txt = "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"
            raise FieldError(fld, f"{name} must have shape {want_txt}, got {arr.shape}")
    # ndarray methods, not np.all / np.min: these checks run on every objective call, where the
    # module functions' dispatch costs several microseconds
    finite = np.isfinite(arr)
    if not finite.all():
        bad = float(arr[~finite].ravel()[0])
        raise FieldError(fld, f"{name} must contain only finite values, found {bad!r}")
    if positive and arr.size and arr.min() <= 0.0:
        raise FieldError(fld, f"{name} must be > 0 everywhere, found {float(arr.min())!r}")
    if nonnegative and arr.size and arr.min() < 0.0:
        raise FieldError(fld, f"{name} must be >= 0 everywhere, found {float(arr.min())!r}")
    return arr


def check_path(path: Any) -> str:
    """Return ``path`` as a str file name; FieldError (field ``"path"``) for anything but str /
    os.PathLike."""
    fld = "path"
    if isinstance(path, bool) or not isinstance(path, (str, os.PathLike)):
        raise FieldError(fld, f"path must be a str or os.PathLike, got {_show(path)}")
    name = os.fspath(path)
    if not isinstance(name, str):
        raise FieldError(fld, f"path must name a file with a str path, got {name!r}")
    return name
