"""``--set KEY=VALUE``: any configuration value from the command line (run, sweep, study)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

try:  # Python >= 3.11
    import tomllib as _toml
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as _toml  # type: ignore[no-redef]

__all__ = ["parse_settings", "set_option"]

#: an example for the help and the error text
EXAMPLE = "sample.limits_particles=16000"


def _value(raw: str) -> Any:
    """A TOML value (``16000``, ``0.5``, ``true``, ``"text"``), or the bare text (``auto``)."""
    try:
        return _toml.loads(f"v = {raw}")["v"]
    except _toml.TOMLDecodeError:
        return raw


def parse_settings(values: tuple[str, ...] | list[str]) -> dict[str, Any]:
    """``KEY=VALUE`` texts -> {dotted key: value}, in order (a later one wins). The keys are
    checked where the configuration is built (an unknown key is a one-line error there)."""
    out: dict[str, Any] = {}
    for text in values:
        key, sep, raw = text.partition("=")
        key = key.strip()
        if not sep or not key or not raw.strip():
            raise click.BadParameter(f"{text!r}: give KEY=VALUE, e.g. {EXAMPLE}",
                                     param_hint="'--set'")
        out[key] = _value(raw.strip())
    return out


def set_option(command: Callable) -> Callable:
    """The ``--set KEY=VALUE`` option (repeatable), passed to the command as ``settings``."""
    return click.option(
        "--set", "settings", multiple=True, metavar="KEY=VALUE",
        help=f"A configuration value, as in the TOML file's sections (e.g. {EXAMPLE}, "
             "material.friction=0.4); repeatable, applied after the other options.")(command)
