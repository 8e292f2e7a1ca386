"""What moves with the car is told from what stands, by the odometry alone (scanmatch/with_car.py)."""

import numpy as np

from navgis.process.scanmatch.with_car import WithCar


def test_a_line_that_keeps_its_distance_is_left_out_and_walls_that_stand_are_kept():
    wc = WithCar()
    y = np.linspace(-3.0, 3.0, 61)
    speed = 1.5
    kept = None
    for k in range(12):                       # 40 Hz would do; 10 Hz keeps the test short
        t, x_car = 0.1 * k, speed * 0.1 * k
        ground_line = np.column_stack([np.full_like(y, 18.0), y])             # 18 m ahead, always
        wall_ahead = np.column_stack([np.full_like(y, 12.0 - x_car), y])     # a wall that stands
        wall_along = np.column_stack([np.linspace(-5, 20, 126) - x_car, np.full(126, 4.0)])  # beside the drive
        pts = np.vstack([ground_line, wall_ahead, wall_along])
        kept = wc.filter(t, (x_car, 0.0, 0.0), pts)
    n = len(y)
    assert not kept[:n].any()                  # the ground line: out, once the car has moved 0.25 m
    assert kept[n:2 * n].all()                 # the wall ahead came nearer: in
    assert kept[2 * n:].mean() > 0.95          # the wall along the motion is continuous: in
    assert wc.left_out >= n


def test_nothing_is_left_out_while_the_car_stands():
    wc = WithCar()
    pts = np.column_stack([np.full(20, 5.0), np.linspace(-1, 1, 20)])
    for k in range(10):
        assert wc.filter(0.1 * k, (0.0, 0.0, 0.0), pts).all()
