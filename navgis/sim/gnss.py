"""A consumer GPS receiver: 1 Hz GGA + RMC with a wandering bias, noise, outliers and dropouts."""

from __future__ import annotations

import datetime as dt

import numpy as np
import pynmea2


def _lat(v: float) -> tuple[str, str]:
    a = abs(v)
    d = int(a)
    return f"{d:02d}{(a - d) * 60:08.5f}", "N" if v >= 0 else "S"


def _lon(v: float) -> tuple[str, str]:
    a = abs(v)
    d = int(a)
    return f"{d:03d}{(a - d) * 60:08.5f}", "E" if v >= 0 else "W"


def gps_errors(t_s: np.ndarray, rng: np.random.Generator, bias_sigma_m: float = 1.5, bias_tau_s: float = 90.0,
               white_sigma_m: float = 0.8, outlier_rate: float = 0.03) -> tuple[np.ndarray, np.ndarray]:
    """East/north error per epoch and an outlier mask: first-order Gauss-Markov bias + white noise."""
    n = len(t_s)
    bias = np.zeros((n, 2))
    b = rng.normal(0.0, bias_sigma_m, 2)
    for k in range(n):
        if k:
            a = np.exp(-(t_s[k] - t_s[k - 1]) / bias_tau_s)
            b = a * b + np.sqrt(1 - a * a) * rng.normal(0.0, bias_sigma_m, 2)
        bias[k] = b
    err = bias + rng.normal(0.0, white_sigma_m, (n, 2))
    outlier = rng.random(n) < outlier_rate
    ang = rng.uniform(0, 2 * np.pi, n)
    mag = rng.uniform(8.0, 25.0, n)
    err[outlier] += np.column_stack([np.cos(ang), np.sin(ang)])[outlier] * mag[outlier, None]
    return err, outlier


def nmea_epoch(when: dt.datetime, lat: float | None, lon: float | None, alt_m: float, quality: int, sats: int,
               hdop: float, speed_mps: float, course_deg: float) -> list[str]:
    """GGA then RMC for one epoch, as a receiver prints them (checksums by pynmea2)."""
    hms = when.strftime("%H%M%S.") + f"{when.microsecond // 10000:02d}"
    if lat is None or lon is None or quality == 0:
        gga = pynmea2.GGA("GP", "GGA", (hms, "", "", "", "", "0", f"{sats:02d}", "", "", "M", "", "M", "", ""))
        rmc = pynmea2.RMC("GP", "RMC", (hms, "V", "", "", "", "", "", "", when.strftime("%d%m%y"), "", "", "N"))
        return [str(gga), str(rmc)]
    la, ns = _lat(lat)
    lo, ew = _lon(lon)
    gga = pynmea2.GGA("GP", "GGA", (hms, la, ns, lo, ew, str(quality), f"{sats:02d}", f"{hdop:.1f}",
                                    f"{alt_m:.1f}", "M", "50.3", "M", "", ""))
    rmc = pynmea2.RMC("GP", "RMC", (hms, "A", la, ns, lo, ew, f"{speed_mps * 1.943844:.2f}", f"{course_deg % 360:.1f}",
                                    when.strftime("%d%m%y"), "", "", "A"))
    return [str(gga), str(rmc)]
