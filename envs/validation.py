"""Checks of env configuration values, so that bad input fails at construction.

Each rule takes the key and the value and raises ``ValueError`` naming the key, what was given
and what is allowed (:class:`RuleError`, whose parts a caller can reword with a longer key path).

Numeric rules reject NaN always, and ``inf`` / ``-inf`` unless the rule is made with ``allow_inf=True``
(for a value where infinity means "no limit"; none of the env keys has one today).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping, Sequence
from numbers import Integral, Real
from typing import Any, NoReturn

Rule = Callable[[str, Any], None]


class RuleError(ValueError):
    """A value that breaks a rule: ``config key '<key>': got <value>, allowed: <allowed>``.

    :param key: the key (or dotted key path, e.g. ``speed_limits.left``) of the value
    :param value: what was given
    :param allowed: what is allowed, in words
    """

    def __init__(self, key: str, value: Any, allowed: str) -> None:
        super().__init__(key, value, allowed)  # all three in ``args``: the error survives pickling
        self.key, self.value, self.allowed = key, value, allowed

    def __str__(self) -> str:
        return f"config key {self.key!r}: got {self.value!r}, allowed: {self.allowed}"


def _fail(key: str, value: Any, allowed: str) -> NoReturn:
    raise RuleError(key, value, allowed)


def is_number(value: Any) -> bool:
    """A real number, not a bool (NaN and infinities included)."""
    return isinstance(value, Real) and not isinstance(value, bool)


def is_finite_number(value: Any) -> bool:
    """A real number, not a bool, neither NaN nor infinite."""
    return _is_allowed_number(value, allow_inf=False)


def _is_allowed_number(value: Any, allow_inf: bool) -> bool:
    if not is_number(value):
        return False
    if isinstance(value, Integral):  # always finite (and math.isnan fails on ints too large for a float)
        return True
    return not math.isnan(value) and (allow_inf or math.isfinite(value))


def number(
    minimum: float | None = None,
    maximum: float | None = None,
    strict_minimum: bool = False,
    allow_inf: bool = False,
) -> Rule:
    """A real number (not a bool, not NaN) within optional bounds.

    :param minimum: lower bound, if any
    :param maximum: upper bound (inclusive), if any
    :param strict_minimum: the lower bound is exclusive
    :param allow_inf: accept ``inf`` / ``-inf`` (within the bounds), for a value where infinity means
        "no limit"; by default only finite numbers pass
    """
    lo = "" if minimum is None else (f"> {minimum}" if strict_minimum else f">= {minimum}")
    hi = "" if maximum is None else f"<= {maximum}"
    text = ("a number (inf allowed)" if allow_inf else "a finite number") + (f" {lo}" if lo else "") + (
        f" and {hi}" if hi else ""
    )

    def check(key: str, value: Any) -> None:
        if not _is_allowed_number(value, allow_inf):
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
    """``True`` or ``False`` (not 0 or 1)."""

    def check(key: str, value: Any) -> None:
        if not isinstance(value, bool):
            _fail(key, value, "True or False")

    return check


def interval(minimum: float | None = None, strict: bool = False, allow_inf: bool = False) -> Rule:
    """A pair ``[lower, upper]`` of numbers with ``lower <= upper`` (``<`` if ``strict``).

    :param minimum: lower bound of ``lower``, if any
    :param strict: ``lower < upper`` rather than ``lower <= upper``
    :param allow_inf: accept infinite ends ("no limit"); by default both ends are finite, never NaN
    """
    order = "<" if strict else "<="
    kind = "numbers (inf allowed)" if allow_inf else "finite numbers"
    text = f"a pair [lower, upper] of {kind} with lower {order} upper" + (
        f" and lower >= {minimum}" if minimum is not None else ""
    )

    def check(key: str, value: Any) -> None:
        if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 2:
            _fail(key, value, text)
        lower, upper = value
        if not (_is_allowed_number(lower, allow_inf) and _is_allowed_number(upper, allow_inf)):
            _fail(key, value, text)
        if lower > upper or (strict and lower == upper) or (minimum is not None and lower < minimum):
            _fail(key, value, text)

    return check


def pair(minimum: float, allow_inf: bool = False) -> Rule:
    """Two numbers, each at least ``minimum``.

    :param minimum: lower bound of both
    :param allow_inf: accept ``inf`` ("no limit"); by default both are finite, never NaN
    """
    text = f"two {'numbers (inf allowed)' if allow_inf else 'finite numbers'}, each >= {minimum}"

    def check(key: str, value: Any) -> None:
        if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 2:
            _fail(key, value, text)
        if not all(_is_allowed_number(v, allow_inf) and v >= minimum for v in value):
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


def text() -> Rule:
    """A non-empty string."""

    def check(key: str, value: Any) -> None:
        if not isinstance(value, str) or not value:
            _fail(key, value, "a non-empty string")

    return check


def mapping(what: str = "a mapping") -> Rule:
    """A mapping (a YAML ``{key: value}``); its entries are not checked.

    :param what: what is allowed, in words (e.g. ``"a mapping of policy keyword arguments"``)
    """

    def check(key: str, value: Any) -> None:
        if not isinstance(value, Mapping):
            _fail(key, value, what)

    return check


def optional(rule: Rule, none_means: str) -> Rule:
    """``None`` or a value that passes ``rule``.

    :param rule: the rule of a value that is not ``None``
    :param none_means: what ``None`` stands for, for the message (e.g. ``"no clipping"``)
    """

    def check(key: str, value: Any) -> None:
        if value is None:
            return
        try:
            rule(key, value)
        except RuleError as error:
            _fail(error.key, error.value, f"None ({none_means}) or {error.allowed}")

    return check


def none_only(reason: str) -> Rule:
    """Only ``None``: for arguments that cannot be given in a configuration file (e.g. a class).

    :param reason: why nothing else is allowed, for the message
    """

    def check(key: str, value: Any) -> None:
        if value is not None:
            _fail(key, value, f"None only ({reason})")

    return check


def not_a_file(key: str, value: Any, what: str, loader: str) -> None:
    """Refuse a file path given for a key of policies: the scenarios take policies and open no files.

    :param key: the key
    :param value: what was given
    :param what: the policies the key takes, in words
    :param loader: the call that loads them from a run folder, for the message
    """
    if isinstance(value, (str, os.PathLike)):
        _fail(key, value, f"{what}, not a file path (the env opens no files): load a run folder's with {loader}")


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
    unknown = sorted(set(config) - set(rules), key=str)  # key=str: a YAML key may be an int
    if unknown:
        raise ValueError(f"unknown config key(s) {unknown} for {owner}; allowed keys: {sorted(rules)}")
    for key, rule in rules.items():
        if key in config:
            rule(key, config[key])
