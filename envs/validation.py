"""Checks of env configuration values, so that bad input fails at construction.

Each rule takes the key and the value and raises ``ValueError`` naming the key, what was given
and what is allowed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from numbers import Integral, Real
from typing import Any

Rule = Callable[[str, Any], None]


def _fail(key: str, value: Any, allowed: str) -> None:
    raise ValueError(f"config key {key!r}: got {value!r}, allowed: {allowed}")


def is_number(value: Any) -> bool:
    return isinstance(value, Real) and not isinstance(value, bool)


def number(minimum: float | None = None, maximum: float | None = None, strict_minimum: bool = False) -> Rule:
    """A real number (not a bool) within optional bounds."""
    lo = "" if minimum is None else (f"> {minimum}" if strict_minimum else f">= {minimum}")
    hi = "" if maximum is None else f"<= {maximum}"
    text = "a number" + (f" {lo}" if lo else "") + (f" and {hi}" if hi else "")

    def check(key: str, value: Any) -> None:
        if not is_number(value):
            _fail(key, value, text)
        if minimum is not None and (value <= minimum if strict_minimum else value < minimum):
            _fail(key, value, text)
        if maximum is not None and value > maximum:
            _fail(key, value, text)

    return check


def integer(minimum: int = 1) -> Rule:
    """An integer (not a bool) of at least ``minimum``."""

    def check(key: str, value: Any) -> None:
        if not isinstance(value, Integral) or isinstance(value, bool) or value < minimum:
            _fail(key, value, f"an integer >= {minimum}")

    return check


def choice(*options: str) -> Rule:
    """One of the given strings."""

    def check(key: str, value: Any) -> None:
        if value not in options:
            _fail(key, value, " | ".join(repr(o) for o in options))

    return check


def boolean() -> Rule:
    def check(key: str, value: Any) -> None:
        if not isinstance(value, bool):
            _fail(key, value, "True or False")

    return check


def interval(minimum: float | None = None, strict: bool = False) -> Rule:
    """A pair ``[lower, upper]`` of numbers with ``lower <= upper`` (``<`` if ``strict``)."""
    order = "<" if strict else "<="
    text = f"a pair [lower, upper] of numbers with lower {order} upper" + (
        f" and lower >= {minimum}" if minimum is not None else ""
    )

    def check(key: str, value: Any) -> None:
        if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 2:
            _fail(key, value, text)
        lower, upper = value
        if not (is_number(lower) and is_number(upper)):
            _fail(key, value, text)
        if lower > upper or (strict and lower == upper) or (minimum is not None and lower < minimum):
            _fail(key, value, text)

    return check


def pair(minimum: float) -> Rule:
    """Two numbers, each at least ``minimum``."""
    text = f"two numbers, each >= {minimum}"

    def check(key: str, value: Any) -> None:
        if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 2:
            _fail(key, value, text)
        if not all(is_number(v) and v >= minimum for v in value):
            _fail(key, value, text)

    return check


def speed_limits() -> Rule:
    """``{"left": [lower, upper], "right": [lower, upper]}`` in km/h, ``0 < lower < upper``."""
    pair = interval(minimum=0.0, strict=True)

    def check(key: str, value: Any) -> None:
        if not isinstance(value, dict) or set(value) != {"left", "right"}:
            _fail(key, value, 'a dict {"left": [lower, upper], "right": [lower, upper]} in km/h')
        for lane, limits in value.items():
            pair(f"{key}.{lane}", limits)

    return check


def callable_or_none() -> Rule:
    def check(key: str, value: Any) -> None:
        if value is not None and not callable(value):
            _fail(key, value, "None or a callable from observation to action")

    return check


def anything() -> Rule:
    def check(key: str, value: Any) -> None:
        return None

    return check


def validate(config: dict, rules: dict[str, Rule], owner: str) -> None:
    """Check every key of ``config`` against ``rules``; unknown keys are errors.

    :param config: the configuration to check
    :param rules: one rule per allowed key
    :param owner: name of the env, for the messages
    """
    unknown = sorted(set(config) - set(rules))
    if unknown:
        raise ValueError(f"unknown config key(s) {unknown} for {owner}; allowed keys: {sorted(rules)}")
    for key, rule in rules.items():
        if key in config:
            rule(key, config[key])
