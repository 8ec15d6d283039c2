"""The temperature colour scale of the tubes, the same in the 3D markers and the animation.

A rope's temperature rise T_i [T_e] is shown on a three-stop ramp, linear in RGB between the
stops, over the fraction f = T_i / T0 of the limit temperature T0 in force (clipped to
[0, 1]; f = 0 when T0 = 0):

========  =====================  =============================================
f         colour (sRGB)          meaning
========  =====================  =============================================
0         #2c7bb6 (blue)         ambient: a rope that has been dark for long
0.5       #ffffbf (pale yellow)  half-way to the limit
1         #d7191c (red)          the hot end: T0, a rope lit for long
========  =====================  =============================================

(ColorBrewer's RdYlBu end and middle colours.)
"""

from __future__ import annotations

from dataclasses import dataclass

COLD = (0x2C / 255, 0x7B / 255, 0xB6 / 255)
MIDDLE = (0xFF / 255, 0xFF / 255, 0xBF / 255)
HOT = (0xD7 / 255, 0x19 / 255, 0x1C / 255)


@dataclass(frozen=True)
class Rgba:
    """A colour, each channel in [0, 1]."""

    r: float
    g: float
    b: float
    a: float = 1.0

    def rgb(self) -> tuple[float, float, float]:
        return (self.r, self.g, self.b)

    def rgba(self) -> tuple[float, float, float, float]:
        return (self.r, self.g, self.b, self.a)

    def with_alpha(self, alpha: float) -> Rgba:
        """The same colour with opacity ``alpha``."""
        return Rgba(self.r, self.g, self.b, alpha)

    def hex(self) -> str:
        """``#rrggbbaa``."""
        return "#" + "".join(f"{round(255 * c):02x}" for c in self.rgba())


def temperature_fraction(temperature: float, limit_temperature: float) -> float:
    """f = T / T0 clipped to [0, 1] (0 when T0 ≤ 0)."""
    if limit_temperature <= 0.0:
        return 0.0
    return min(1.0, max(0.0, temperature / limit_temperature))


def temperature_colour(temperature: float, limit_temperature: float) -> Rgba:
    """The scale's colour of a rope at ``temperature`` with limit ``limit_temperature`` (both T_e)."""
    f = temperature_fraction(temperature, limit_temperature)
    low, high, s = (COLD, MIDDLE, 2.0 * f) if f <= 0.5 else (MIDDLE, HOT, 2.0 * f - 1.0)
    r, g, b = (lo + s * (hi - lo) for lo, hi in zip(low, high, strict=True))
    return Rgba(r, g, b)
