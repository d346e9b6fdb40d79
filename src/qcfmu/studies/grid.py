"""Grids of study values: ``START:STOP:STEP`` (inclusive), ``a,b,c`` or one value.

One parser for every grid option of the studies (``--speeds``, ``--lengths``,
``--dampings``, ``--stiffnesses``, ``--seeds``) and one for ISO 8608 class
lists (``--classes``).  A grid is bounded: every value must be finite and
pass the option's range check, and a grid of more than :data:`MAX_VALUES`
values is refused before it is built.  Errors are ParameterError naming the
option and the allowed range.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from qcfmu.core.iso8608 import CLASSES, class_code
from qcfmu.core.parameters import ParameterError, check_speed_kmh, road_spec

#: Most values one grid option may give.
MAX_VALUES = 10_000

_FORMS = "give START:STOP:STEP (e.g. 5:40:1), a list a,b,c, or one number"


def parse_grid(
    text: str, option: str, check: Callable[[float], float] = float, max_values: int = MAX_VALUES
) -> tuple:
    """The values of a grid option, in order, without repeats.

    ``check(value)`` returns the value (as float or int) or raises
    ParameterError stating the allowed range; its message is prefixed with
    ``option`` and the text.  START and STOP are checked before the grid is
    expanded, so ``20:inf:10`` or ``0:3e7:1`` fail at once.
    """
    text = str(text).strip()

    def checked(v: float):
        try:
            x = check(v)
        except ParameterError as exc:
            raise ParameterError(f"{option} {text!r}: {exc}") from None
        if not math.isfinite(x):
            raise ParameterError(f"{option} {text!r}: {v!r} is not a finite number")
        return x

    ranged = ":" in text
    fields = text.split(":") if ranged else [x for x in text.split(",") if x.strip()]
    try:
        parts = [float(x) for x in fields]
    except ValueError:
        parts = []
    if not parts or (ranged and len(parts) != 3):
        raise ParameterError(f"{option} {text!r} is not a grid: {_FORMS}")
    if ranged:
        a, b, s = parts
        checked(a)
        checked(b)
        if not (math.isfinite(s) and s > 0) or b < a:
            raise ParameterError(
                f"{option} {text!r}: need START <= STOP and a finite STEP > 0 in START:STOP:STEP"
            )
    n = int(math.floor((b - a) / s + 1e-9)) + 1 if ranged else len(parts)
    if n > max_values:
        raise ParameterError(
            f"{option} {text!r} gives {n} values; at most {max_values} are allowed"
        )
    values = [round(a + i * s, 12) for i in range(n)] if ranged else parts
    out: list = []
    for v in values:
        x = checked(v)
        if x not in out:
            out.append(x)
    return tuple(out)


def speed_grid(text: str, option: str = "--speeds") -> tuple[float, ...]:
    """Speeds [km/h] in the road speed's range (see :func:`check_speed_kmh`)."""
    return parse_grid(text, option, check_speed_kmh)


def seed_grid(text: str, option: str = "--seeds") -> tuple[int, ...]:
    """Random-phase seeds: whole numbers in the ISO 8608 seed's range."""
    spec = road_spec("seed")

    def check(v: float) -> int:
        if not (math.isfinite(v) and v == int(v)):
            raise ParameterError(
                f"seed = {v!r} is not a whole number; allowed range {spec.range_text()}"
            )
        return int(spec.check(int(v)))

    return parse_grid(text, option, check)


def parse_classes(text: str, option: str = "--classes") -> tuple[str, ...]:
    """ISO 8608 class letters from ``A-E``, ``ABC``, ``A,C,E`` (or codes 1..8)."""

    s = str(text).replace(",", "").replace(" ", "").upper()
    if "-" in s:
        i, j = (CLASSES.find(s[0]), CLASSES.find(s[2])) if len(s) == 3 else (-1, -1)
        if i < 0 or j < i:
            raise ParameterError(
                f"{option} {text!r}: use a range such as A-E, or ABC, or "
                f"A,C,E (classes {CLASSES[0]}..{CLASSES[-1]})"
            )
        s = CLASSES[i : j + 1]
    if not s:
        raise ParameterError(
            f"{option} {text!r}: at least one ISO 8608 class "
            f"({CLASSES[0]}..{CLASSES[-1]}) is needed"
        )
    out: list[str] = []
    for c in s:
        try:
            letter = CLASSES[class_code(c) - 1]
        except ValueError as exc:
            raise ParameterError(f"{option} {text!r}: {exc}") from None
        if letter not in out:
            out.append(letter)
    return tuple(out)
