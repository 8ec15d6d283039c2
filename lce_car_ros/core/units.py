"""Scale factors between the paper's dimensionless groups and SI (REP 103).

With τ = ``time_scale`` [s], L_i = ``length_scale`` [m], m = ``ball_mass`` [kg] and
T_e = ``ambient_temperature`` [K] (section 2.3 of the paper):

==================  ==========================  =========================
quantity            dimensionless               SI
==================  ==========================  =========================
time                t̄                           t = t̄ τ  [s]
angle               θ                           θ  [rad]
angular velocity    ω̄                           ω = ω̄ / τ  [rad/s]
length              x̄, R̄, L̄0                     x = x̄ L_i  [m]
linear speed        v̄ = ω̄ R̄                     v = v̄ L_i / τ  [m/s]
torque              M̄                           M = M̄ m L_i² / τ²  [N·m]
force               F̄                           F = F̄ m L_i / τ²  [N]
energy, work        W̄                           W = W̄ m L_i² / τ²  [J]
temperature         T̄ (rise over ambient)       T = T_e (1 + T̄)  [K]
==================  ==========================  =========================
"""

from __future__ import annotations

from dataclasses import dataclass

from lce_car_ros.core.schema import Parameters

KELVIN_AT_ZERO_CELSIUS = 273.15


@dataclass(frozen=True)
class Scales:
    """The four SI scales and the conversions they define."""

    time_s: float
    length_m: float
    mass_kg: float
    ambient_k: float

    @classmethod
    def of(cls, parameters: Parameters) -> Scales:
        return cls(
            parameters.time_scale,
            parameters.length_scale,
            parameters.ball_mass,
            parameters.ambient_temperature,
        )

    def seconds(self, t: float) -> float:
        return t * self.time_s

    def angular_velocity(self, omega: float) -> float:
        """rad/s from ω̄."""
        return omega / self.time_s

    def metres(self, x: float) -> float:
        return x * self.length_m

    def speed(self, v: float) -> float:
        """m/s from v̄."""
        return v * self.length_m / self.time_s

    @property
    def torque_unit(self) -> float:
        """N·m per unit of dimensionless torque (also J per unit of work)."""
        return self.mass_kg * self.length_m**2 / self.time_s**2

    def torque(self, m: float) -> float:
        return m * self.torque_unit

    def force(self, f: float) -> float:
        """N from F̄."""
        return f * self.mass_kg * self.length_m / self.time_s**2

    def kelvin(self, temperature_rise: float) -> float:
        return self.ambient_k * (1.0 + temperature_rise)

    def celsius(self, temperature_rise: float) -> float:
        return self.kelvin(temperature_rise) - KELVIN_AT_ZERO_CELSIUS

    def temperature_rise(self, celsius: float) -> float:
        """Inverse of :meth:`celsius`."""
        return (celsius + KELVIN_AT_ZERO_CELSIUS) / self.ambient_k - 1.0
