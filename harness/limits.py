"""The bounds a run is given (time, memory, seed), checked where the user gives
them: the command line and experiment files share these rules, so a value one
accepts the other accepts too, and nothing starts with a bound the runner could
not apply (a NaN deadline, a cap ``setrlimit`` overflows, a seed numpy refuses).

Each check returns the value, typed, or raises ``HarnessError`` with the
problem in words; callers put the option or field name in front.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar

from .errors import HarnessError

T = TypeVar("T")

#: The longest time limit a run may have: eleven and a half days. Far beyond any
#: protocol's, and far below what the runner's timers can represent.
MAX_TIME_LIMIT_S = 1_000_000.0
#: The largest address-space cap, in MB (16 TiB); 0 means no cap.
MAX_MEMORY_LIMIT_MB = 16 * 1024 * 1024
#: Seeds are unsigned 32-bit integers, what every random generator in use accepts.
MAX_SEED = 2**32 - 1


def _number(value: object) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        return float(value)
    except OverflowError:  # an integer beyond any float
        return math.inf


def time_limit(value: object) -> float:
    """Seconds per run: a finite number above 0, at most ``MAX_TIME_LIMIT_S``."""
    number = _number(value)
    if number is None or not math.isfinite(number) or not 0 < number <= MAX_TIME_LIMIT_S:
        raise HarnessError(f"must be a number of seconds above 0 and at most {MAX_TIME_LIMIT_S:.0f}, got {value!r}")
    return number


def memory_limit(value: object) -> int | None:
    """MB of address space per run: an integer from 0 (no cap, None) to ``MAX_MEMORY_LIMIT_MB``."""
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_MEMORY_LIMIT_MB:
        raise HarnessError(f"must be an integer number of MB from 0 (no cap) to {MAX_MEMORY_LIMIT_MB}, got {value!r}")
    return value or None


def seed(value: object) -> int:
    """A random seed: an integer from 0 to ``MAX_SEED``."""
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_SEED:
        raise HarnessError(f"must be an integer from 0 to {MAX_SEED}, got {value!r}")
    return value


def count(value: object, largest: int, what: str) -> int:
    """A number of things (instances, repetitions, workers): 1 to ``largest``."""
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= largest:
        raise HarnessError(f"must be an integer number of {what} from 1 to {largest}, got {value!r}")
    return value


def checked(name: str, check: Callable[..., T], value: object, *args: Any) -> T:
    """``check(value, *args)``, its error prefixed with ``name`` (an option or a field)."""
    try:
        return check(value, *args)
    except HarnessError as error:
        raise HarnessError(f"{name}: {error}") from None
