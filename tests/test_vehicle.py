"""The bicycle model against exact circular motion, and the car following its path."""

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString

from navgis.process.dead_reckoning import dead_reckon, integrate_bicycle
from navgis.model import WheelOdometry
from navgis.sim.scene import SCENES
from navgis.sim.vehicle import bicycle_step, drive


def test_constant_steering_drives_the_exact_circle():
    wheelbase, delta, v = 0.5, np.deg2rad(10.0), 1.0
    radius = wheelbase / np.tan(delta)
    n, dt = 2000, 0.01
    x, y, yaw = integrate_bicycle(np.full(n, v), np.full(n, delta), np.full(n, dt), wheelbase)
    t = np.arange(n + 1) * dt
    w = v / radius
    assert yaw == pytest.approx(w * t, abs=1e-9)
    assert x == pytest.approx(radius * np.sin(w * t), abs=1e-9)
    assert y == pytest.approx(radius * (1 - np.cos(w * t)), abs=1e-9)


def test_simulator_step_and_dead_reckoning_agree():
    x, y, yaw = 0.0, 0.0, 0.3
    for _ in range(100):
        x, y, yaw = bicycle_step(x, y, yaw, 1.2, 0.2, 0.5, 0.01)
    xs, ys, yaws = integrate_bicycle(np.full(100, 1.2), np.full(100, 0.2), np.full(100, 0.01), 0.5, yaw0=0.3)
    assert (xs[-1], ys[-1], yaws[-1]) == pytest.approx((x, y, yaw), abs=1e-12)


def test_dead_reckoning_refuses_time_going_backwards():
    from navgis.errors import InputError

    odo = WheelOdometry(np.array([0, 20, 10]), np.ones(3), np.zeros(3))
    with pytest.raises(InputError, match="record 2"):
        dead_reckon(odo, 0.5)
    with pytest.raises(InputError, match="no(ne)? "):
        dead_reckon(None, 0.5)


@pytest.mark.parametrize("name", sorted(SCENES))
def test_car_follows_each_scene_path_at_walking_speed(name):
    scene = SCENES[name]()
    p = drive(scene)
    dev = shapely.distance(LineString(scene.path), shapely.points(np.column_stack([p.x, p.y])))
    assert dev.max() < 0.1  # pure pursuit keeps within 10 cm of the path
    assert p.speed_mps.max() == pytest.approx(1.0, abs=0.01)
    assert p.speed_mps[-1] < 1e-3  # it stops at the end
    assert np.abs(p.steering_rad).max() <= np.deg2rad(30.0) + 1e-9
    if name == "ramp":
        # it pitches nose-up on the 8 % ramp (ROS: negative pitch is nose up)
        assert np.rad2deg(p.pitch).min() == pytest.approx(-np.rad2deg(np.arctan(0.08)), abs=0.2)
