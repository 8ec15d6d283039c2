"""Figures of a fit: the data against the fit (ω), the residuals, and a corner plot of the
estimates' Gaussian posterior (from the Gauss–Newton covariance)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lce_car_ros.estimation.fit import FitResult
from lce_car_ros.estimation.forward import predict
from lce_car_ros.estimation.measured import Measurement

CORNER_SAMPLES = 4000


def write_figures(result: FitResult, data: Measurement, directory: Path, prefix: str = "fit") -> list[Path]:
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    out: list[Path] = []
    model = predict(result.parameters, data.t_s)
    t = data.t_s
    measured_omega = np.gradient(data.theta_rad, t)
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    axes[0].plot(t, measured_omega, ".", ms=1.5, color="0.55", label="measured (difference of readings)")
    axes[0].plot(t, model.omega_rad_s, "-", lw=1.0, color="C3", label="fit")
    axes[0].set_ylabel("ω [rad/s]")
    axes[0].legend(loc="lower right")
    axes[1].plot(t, result.residuals * 1e3, ".", ms=1.5, color="C0")
    axes[1].axhline(0.0, color="k", lw=0.5)
    axes[1].set_ylabel("residual θ [mrad]")
    axes[1].set_xlabel("t [s]")
    axes[1].set_title(f"RMS {result.residual_rms_rad * 1e3:.3f} mrad; Ljung–Box p = {result.whiteness.p_value:.2f}",
                      fontsize=9)
    fig.tight_layout()
    out.append(_save(fig, directory / f"{prefix}_data.png"))
    plt.close(fig)

    names = [n for n in result.names if n in result.estimates]
    k = len(names)
    se = np.array([result.estimates[n].stderr for n in names])
    cov = result.correlation * np.outer(se, se)
    mean = np.array([result.estimates[n].value for n in names])
    draws = np.random.default_rng(0).multivariate_normal(mean, cov, CORNER_SAMPLES, method="eigh")
    fig, axes = plt.subplots(k, k, figsize=(1.7 * k + 1, 1.7 * k + 1), squeeze=False)
    for i in range(k):
        for j in range(k):
            ax = axes[i, j]
            if j > i:
                ax.axis("off")
                continue
            if i == j:
                ax.hist(draws[:, i], bins=40, color="C0", histtype="step")
            else:
                ax.plot(draws[:, j], draws[:, i], ".", ms=0.6, alpha=0.4, color="C0")
            ax.tick_params(labelsize=5)
            if i == k - 1:
                ax.set_xlabel(names[j], fontsize=6)
            if j == 0 and i > 0:
                ax.set_ylabel(names[i], fontsize=6)
    fig.suptitle("estimates: Gaussian approximation at the optimum", fontsize=9)
    fig.tight_layout()
    out.append(_save(fig, directory / f"{prefix}_corner.png"))
    plt.close(fig)
    return out


def _save(fig: object, path: Path) -> Path:
    fig.savefig(path, dpi=110)  # type: ignore[attr-defined]
    return path


def tracking_figure(path: Path, off_at_s: float = 20.0, until_s: float = 40.0) -> Path:
    """The tracker's filter and monitor (as the node runs them) on a stand-in car, light off at ``off_at_s``."""
    import math  # noqa: PLC0415

    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    from lce_car_ros.core.schema import Parameters  # noqa: PLC0415
    from lce_car_ros.estimation.filter import InnovationMonitor  # noqa: PLC0415
    from lce_car_ros.estimation.sensor import Encoder, effective_variance  # noqa: PLC0415
    from lce_car_ros.estimation.synthetic import EncoderCar, tracker_after_lead  # noqa: PLC0415

    p = Parameters()
    enc = Encoder()
    car = EncoderCar(p, enc, seed=7)
    f = tracker_after_lead(car, math.sqrt(effective_variance(enc.noise_rad, enc.resolution_rad)))
    monitor = InnovationMonitor()
    rows = []
    while car.t_s < until_s:
        if abs(car.t_s - off_at_s) < 1e-9:
            car.set_parameters(p.replace(limit_temperature=0.0))
        t, y = car.read()
        f.predict_to(t)
        nu, s = f.update(y)
        level = monitor.add(nu, s)
        est, truth = f.estimates(), car.truth()
        rows.append((t, truth["omega_rad_s"], est["omega_rad_s"][0], truth["temperature_1"], est["temperature_1"][0],
                     est["temperature_1"][1], max(monitor.p_value, 1e-300), {"OK": 0, "WARN": 1, "ERROR": 2}[level]))
    a = np.asarray(rows)
    fig, axes = plt.subplots(3, 1, figsize=(9, 7.5), sharex=True)
    axes[0].plot(a[:, 0], a[:, 1], color="0.3", lw=1.2, label="car (truth, never seen)")
    axes[0].plot(a[:, 0], a[:, 2], "--", color="C3", lw=1.0, label="tracked")
    axes[0].set_ylabel("ω [rad/s]")
    axes[0].legend(loc="upper right", fontsize=8)
    axes[1].plot(a[:, 0], a[:, 3], color="0.3", lw=1.2, label="rope 1 (truth)")
    axes[1].fill_between(a[:, 0], a[:, 4] - 2 * a[:, 5], a[:, 4] + 2 * a[:, 5], color="C0", alpha=0.3, lw=0,
                         label="tracked ± 2σ")
    axes[1].plot(a[:, 0], a[:, 4], color="C0", lw=0.8)
    axes[1].set_ylabel("T₁ [T_e]")
    axes[1].legend(loc="upper right", fontsize=8)
    axes[2].semilogy(a[:, 0], a[:, 6], color="C2", lw=0.8, label="innovation test p-value")
    axes[2].set_ylim(1e-20, 2)
    ax2 = axes[2].twinx()
    ax2.step(a[:, 0], a[:, 7], where="post", color="C3", lw=1.0, label="level")
    ax2.set_yticks([0, 1, 2], ["OK", "WARN", "ERROR"])
    axes[2].set_xlabel("t [s] (sensor clock)")
    for ax in axes:
        ax.axvline(off_at_s, color="k", lw=0.6, ls=":")
    axes[0].set_title(f"tracker (64-member EnKF) on a stand-in car; the light goes off at t = {off_at_s:g} s",
                      fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)
    return path


def main() -> None:
    """Regenerate the figures of docs/twin_of_a_car.md into docs/img (overwrites them)."""
    from lce_car_ros.core.schema import Parameters  # noqa: PLC0415
    from lce_car_ros.estimation.fit import fit  # noqa: PLC0415
    from lce_car_ros.estimation.sensor import Encoder  # noqa: PLC0415
    from lce_car_ros.estimation.synthetic import record  # noqa: PLC0415

    out = Path(__file__).resolve().parents[2] / "docs" / "img"
    d = Parameters()
    truth = d.replace(mass_ratio=1.8, ball_offset=2.2, damping=0.012, rolling_resistance=0.008)
    data = record(truth, Encoder(offset_rad=0.7), 30.0, seed=11)
    result = fit(data, ["mass_ratio", "ball_offset", "damping", "rolling_resistance"], d)
    for written in write_figures(result, data, out, prefix="twin_of_a_car_fit"):
        print(written)
    print(tracking_figure(out / "twin_of_a_car_tracking.png"))


if __name__ == "__main__":
    main()
