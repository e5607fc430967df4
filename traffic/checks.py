"""Validation at the boundary: the checks every package shares (traffic is a leaf, so the others
may import them). Each raises ``ValueError`` with one line that names the parameter, the bad value
and what is accepted, in the style of scikit-learn's parameter validation.

>>> check_int("num_envs", 4.0, low=1)
4
>>> check_choice("layout", "paper", ("dense", "paper"))
'paper'
"""

from __future__ import annotations

import numbers
from typing import Any, Iterable, Sequence


def as_float(value, default: float = float("nan")) -> float:
    """``float(value)``, or ``default`` (NaN) when ``value`` is not a number, so that one range test
    rejects both a bad value and a non-number with the same message.

    >>> as_float("2.5"), as_float("fast"), as_float(None, -1.0)
    (2.5, nan, -1.0)
    """
    try:
        return float(value)
    except (TypeError, ValueError):
        return default


def check_int(name: str, value, low: int | None = None, high: int | None = None) -> int:
    """``value`` as an ``int`` when it is a whole number (``4``, ``4.0``, ``np.int64(4)``; not
    ``True``) within ``[low, high]`` (either bound optional), else a ``ValueError`` naming
    ``name``.

    >>> check_int("episodes", 0, low=1)
    Traceback (most recent call last):
    ...
    ValueError: episodes=0 must be an integer >= 1
    """
    ok = not isinstance(value, bool) and isinstance(value, numbers.Real)
    if ok:
        try:
            ok = float(value).is_integer()
        except (OverflowError, ValueError):  # inf, nan
            ok = False
    if ok and (low is None or int(value) >= low) and (high is None or int(value) <= high):
        return int(value)
    if low is not None and high is not None:
        bound = f" in {low}..{high}"
    elif low is not None:
        bound = f" >= {low}"
    elif high is not None:
        bound = f" <= {high}"
    else:
        bound = ""
    raise ValueError(f"{name}={value!r} must be an integer{bound}")


def check_choice(name: str, value, choices: Sequence[str]) -> str:
    """``value`` when it is one of ``choices``, else a ``ValueError`` listing them.

    >>> check_choice("scenario", "ramp", ("merge", "exit"))
    Traceback (most recent call last):
    ...
    ValueError: unknown scenario 'ramp'; accepted: merge, exit
    """
    if value not in choices:
        raise ValueError(f"unknown {name} {value!r}; accepted: {', '.join(choices)}")
    return value


def check_keys(what: str, keys: Iterable[str], accepted: Sequence[str]) -> None:
    """A ``ValueError`` naming every key of ``keys`` not in ``accepted`` (e.g. a config dict's
    unknown options), listing the accepted ones.

    >>> check_keys("reset option", {"episode": 0, "seed": 1}, ("episode",))
    Traceback (most recent call last):
    ...
    ValueError: unknown reset option(s) seed; accepted: episode
    """
    unknown = set(keys) - set(accepted)
    if unknown:
        raise ValueError(f"unknown {what}(s) {', '.join(sorted(unknown))}; accepted: {', '.join(accepted)}")


def read_document(path, what: str, error: type[Exception] = ValueError) -> Any:
    """The parsed content of a user's JSON (``*.json``) or TOML (any other name) file, or one
    line naming it: ``{what} 'PATH' does not exist`` / ``is not a text file`` / ``is not valid
    JSON (line L, column C: reason)`` / ``is not valid TOML (reason)``, raised as ``error``.

    >>> read_document("/nonexistent/presets.json", "presets file")
    Traceback (most recent call last):
    ...
    ValueError: presets file '/nonexistent/presets.json' does not exist
    """
    import json
    from pathlib import Path

    try:  # Python >= 3.11
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover
        import tomli as tomllib

    path = Path(path)
    is_json = path.suffix.lower() == ".json"
    try:
        text = path.read_text()
        return json.loads(text) if is_json else tomllib.loads(text)
    except (FileNotFoundError, IsADirectoryError, NotADirectoryError):
        raise error(f"{what} {str(path)!r} does not exist") from None
    except UnicodeDecodeError:
        raise error(f"{what} {str(path)!r} is not a text file") from None
    except json.JSONDecodeError as exc:
        raise error(
            f"{what} {str(path)!r} is not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})"
        ) from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{what} {str(path)!r} is not valid TOML ({exc})") from None
