"""Angles written as fractions of pi ("pi/5", "2pi/5", "0.2 pi"): the one parser shared by the
``ekt`` command line and taichi-shear's parameters (pure Python, so ``ekt`` stays free of Taichi)."""

from __future__ import annotations

import math
import re

PI_FRACTION = re.compile(r"^\s*(\d*\.?\d*)\s*\*?\s*pi\s*(?:/\s*(\d+\.?\d*))?\s*$")


def pi_fraction(text: str) -> float | None:
    """The angle (rad) of a text such as "pi/5", else None (a plain number is not matched);
    ValueError for a zero denominator ("pi/0")."""
    m = PI_FRACTION.match(text.lower())
    if not m:
        return None
    num = float(m.group(1)) if m.group(1) not in ("", ".") else 1.0
    den = float(m.group(2)) if m.group(2) else 1.0
    if den == 0.0:
        raise ValueError(f"angle {text!r} divides by zero")
    return num * math.pi / den


def angle_arg(text: str) -> float:
    """argparse type: radians, or a fraction of pi (a bad one: argparse's error, with why)."""
    import argparse

    try:
        value = pi_fraction(text)
        return float(text) if value is None else value
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{text!r} is not an angle (a number in rad or a "
                                         f"fraction of pi such as 'pi/5'): {exc}") from exc
