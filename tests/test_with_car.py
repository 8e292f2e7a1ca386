"""What moves with the car is told from what stands, by the odometry and the beams' free space
(scanmatch/with_car.py), on scans ray-cast from segments as a UTM-30LX would see them."""

import numpy as np
import pytest

from navgis.process.scanmatch.with_car import WithCar

ANGLES = np.linspace(-0.75 * np.pi, 0.75 * np.pi, 1081)
DIRECTIONS = np.column_stack([np.cos(ANGLES), np.sin(ANGLES), np.zeros_like(ANGLES)])
SENSOR = np.array([0.2, 0.0])


def _cast(segments: list[tuple[tuple[float, float], tuple[float, float]]]) -> np.ndarray:
    """Ranges from the sensor (car frame) to the nearest segment; NaN where a beam meets none."""
    r = np.full(len(ANGLES), np.inf)
    d = DIRECTIONS[:, :2]
    for (ax, ay), (bx, by) in segments:
        e = np.array([bx - ax, by - ay])
        w = np.array([ax, ay]) - SENSOR
        den = d[:, 0] * (-e[1]) - d[:, 1] * (-e[0])
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (w[0] * (-e[1]) - w[1] * (-e[0])) / den
            u = (d[:, 0] * w[1] - d[:, 1] * w[0]) / den
        hit = (np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
        r[hit] = np.minimum(r[hit], t[hit])
    r[~np.isfinite(r) | (r > 29.0)] = np.nan
    return r


def _points(r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ok = np.isfinite(r)
    return SENSOR + DIRECTIONS[ok, :2] * r[ok, None], np.flatnonzero(ok)


def _drive(backend: str, with_line: bool = True, speed: float = 1.5):
    wc = WithCar(DIRECTIONS, SENSOR, 0.3, 29.0, backend=backend)
    masks = []
    for k in range(60):                          # 1.5 s at 40 Hz
        x_car = speed * k / 40.0
        world = [((12.0, -3.5), (12.0, -2.5)),   # a wall ahead, standing
                 ((-5.0, 4.0), (40.0, 4.0))]      # a long wall beside the drive, grazing far ahead
        segs = [((ax - x_car, ay), (bx - x_car, by)) for (ax, ay), (bx, by) in world]
        if with_line:                             # the ramp's ground line: 18 m ahead, always
            segs.append(((18.0, -2.0), (18.0, 2.0)))
        r = _cast(segs)
        pts, beam = _points(r)
        masks.append((pts, wc.filter(k / 40.0, (x_car, 0.0, 0.0), pts, r)))
    return wc, masks


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_a_line_that_keeps_its_distance_is_left_out_and_walls_that_stand_are_kept(backend):
    wc, masks = _drive(backend)
    pts, keep = masks[-1]
    line = np.abs(pts[:, 0] - 18.0) < 0.05
    ahead = np.abs(pts[:, 0] - (12.0 - 1.5 * 59 / 40)) < 0.05
    along = np.abs(pts[:, 1] - 4.0) < 0.05
    assert line.sum() > 20 and ahead.sum() > 20 and along.sum() > 100
    assert (~keep[line]).mean() > 0.9             # the line: out, once the car has driven 0.75 m
    assert keep[ahead].all()                      # the wall ahead came nearer: in
    assert keep[along].all()                      # the wall along, sparse at grazing angles: in
    assert wc.left_out >= line.sum()
    # nothing is left out before the car has moved far enough to tell
    early_pts, early_keep = masks[10]
    assert early_keep.all()


def test_backends_agree_and_nothing_goes_while_the_scene_stands():
    a = _drive("numba")[1]
    b = _drive("numpy")[1]
    assert all(np.array_equal(ka, kb) for (_, ka), (_, kb) in zip(a, b))
    _, still = _drive("numba", with_line=False)
    assert all(k.all() for _, k in still)        # every return stands: none is left out


def test_nothing_is_left_out_while_the_car_stands():
    _, masks = _drive("numba", speed=0.0)
    assert all(k.all() for _, k in masks)
