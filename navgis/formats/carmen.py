"""CARMEN robot logs (.clf, .log; plain, .gz, .bz2): lasers, odometry, parameters.

Understands FLASER/RLASER (old and new layouts), ROBOTLASER1, RAWLASER1..4, ODOM, PARAM and
comments. The odometry is the FLASER lines' odometry fields (each scan's own pose) when every front
scan has them, else the ODOM lines.
Times are the IPC timestamp, or the logger timestamp where the IPC one is zero; relative times
stay relative. A clock that cannot order the log (all zero, stuck at one value, running
backwards) is rebuilt from the file's order at the odometry's cadence, with a warning. A stream whose clock jumps back by more than a minute is taken to
have wrapped and is made continuous. Small backward steps (the Intel log has 631) are put back
in time order, and both are reported. A reading at the laser's maximum range is a no-return
(+inf, ROS REP 117).
"""

from __future__ import annotations

import math
from decimal import ROUND_HALF_EVEN, Decimal, InvalidOperation
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..model import GpsFixes, LaserScans, LaserSpec, NmeaLog, PoseOdometry, Rig, Survey
from ..model.rig import LaserMount, mount_matrix
from .textlog import SkipLog, iter_lines

WRAP_JUMP_S = 60.0
# SICK LMS in CARMEN: 81.83 m is what the logger writes for "no return" (range overflow).
SICK_MAX_RANGE_M = 81.83
LASER_KINDS = {"FLASER": "front", "RLASER": "rear", "ROBOTLASER1": "front", "ROBOTLASER2": "rear",
               "RAWLASER1": "laser1", "RAWLASER2": "laser2", "RAWLASER3": "laser3", "RAWLASER4": "laser4"}


@dataclass
class _Stream:
    stamps: list[int | None] = field(default_factory=list)
    rows: list[np.ndarray] = field(default_factory=list)
    geometry: tuple[float, float, float, float] | None = None  # start angle, fov, resolution, max range
    lines: list[int] = field(default_factory=list)


def _seconds_ns(text: str) -> int:
    """Exact nanoseconds from a decimal seconds string (a float64 would lose ~100 ns at 1e9 s).

    Garbage such as 1.08e-42 (uninitialised memory in some logs) rounds to 0, i.e. "no time".
    """
    try:
        value = Decimal(text)
    except InvalidOperation:
        raise ValueError(f"timestamp {text!r} is not a number") from None
    if not value.is_finite():
        raise ValueError(f"timestamp {text!r} is not a number")
    if abs(value) > 9e9:   # past the year 2255, or a damaged digit: no int64 of nanoseconds holds it
        raise ValueError(f"timestamp {text!r} is out of range (expected seconds, e.g. 1134865053.892)")
    return int((value * 1_000_000_000).to_integral_value(ROUND_HALF_EVEN))


def _trailing_time(rest: list[str]) -> int | None:
    """ipc_timestamp [host logger_timestamp] (new layout) or timestamp (old) after the payload, in ns."""
    if len(rest) >= 3:
        ipc, logger = _seconds_ns(rest[-3]), _seconds_ns(rest[-1])
        return ipc if ipc != 0 else logger
    if len(rest) == 1:
        return _seconds_ns(rest[0])
    return None


def _floats(tokens: list[str], what: str) -> np.ndarray:
    try:
        return np.array(tokens, dtype=np.float64)
    except ValueError:
        raise ValueError(f"{what}: a value is not a number") from None


def _num(params: dict[str, str], key: str, default: float, lo: float = -math.inf, hi: float = math.inf) -> float:
    """A numeric PARAM, or `default` where the log has none or a value that is no finite number in [lo, hi]
    (a damaged line must not stop the log from being read)."""
    try:
        v = float(params[key])
    except (KeyError, ValueError):
        return default
    return v if math.isfinite(v) and lo <= v <= hi else default


def _spec_for(kind: str, n: int, geometry: tuple[float, float, float, float] | None, params: dict[str, str]) -> LaserSpec:
    if geometry is not None:
        start, fov, res, max_range = geometry
        inc = res if res > 0 else fov / max(n - 1, 1)
    else:
        side = "front" if kind in ("FLASER",) else "rear"
        fov = math.radians(_num(params, f"robot_{side}_laser_fov", _num(params, "laser_front_laser_fov", 180.0, 1, 360), 1, 360))
        inc = fov / n if n % 2 == 0 else fov / max(n - 1, 1)  # 180 readings: 1 degree each; 181: both ends included
        start = -fov / 2
        max_range = _num(params, f"laser_{side}_laser_max_range",
                         _num(params, "robot_front_laser_max", SICK_MAX_RANGE_M, 0.1, 1000), 0.1, 1000)
    return LaserSpec(model=f"CARMEN {kind}", angle_min_rad=float(start), angle_increment_rad=float(inc), beam_count=n,
                     range_min_m=0.0, range_max_m=float(max_range), scan_period_s=0.0, time_increment_s=0.0,
                     range_sigma_m=0.01)


def _to_ns(stamps: list[int | None], name: str, warnings: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Stamps in ns with zero and missing times filled and wraps made continuous; and the order that sorts them."""
    t = np.array([-1 if s is None else s for s in stamps], dtype=np.int64)
    missing = t <= 0
    missing[0] = missing[0] and t[0] < 0  # a log may legitimately start at time 0
    if missing.any() and not missing.all():
        # Zero or absent times take the time of the record before them in the file.
        idx = np.where(~missing, np.arange(len(t)), 0)
        np.maximum.accumulate(idx, out=idx)
        t = np.where(missing, t[idx], t)
        t[t < 0] = 0
        warnings.append(f"{name}: {int(missing.sum())} records without a time; given the time of the record before")
    elif missing.all() and len(t) > 1:
        t = np.arange(len(t), dtype=np.int64) * 1_000_000_000  # no clock at all: one record a second, in file order
        warnings.append(f"{name}: no timestamps; records spaced 1 s apart in file order")
    jump_ns = int(WRAP_JUMP_S * 1e9)
    if len(t) > 2:
        # A lone time far behind its neighbours is garbage (the Intel corrected log has some): fill it.
        lone = np.flatnonzero((t[1:-1] < t[:-2] - jump_ns) & (t[2:] >= t[:-2] - jump_ns)) + 1
        if len(lone):
            t[lone] = t[lone - 1]
            warnings.append(f"{name}: {len(lone)} isolated times far out of sequence; given the time of the record before")
    if len(t) > 1:
        d = np.diff(t)
        jumps = np.flatnonzero(d < -jump_ns)
        if len(jumps):
            offset = np.zeros(len(t), dtype=np.int64)
            for j in jumps:
                step = int(np.median(d[max(0, j - 20):j])) if j else 0
                offset[j + 1:] += -d[j] + max(step, 0)
            t = t + offset
            warnings.append(f"{name}: clock jumped back {len(jumps)} time(s) by more than {WRAP_JUMP_S:.0f} s; made continuous")
        back = np.diff(t) < 0
        if back.any():
            warnings.append(f"{name}: {int(back.sum())} records out of time order (by up to {-np.diff(t).min() * 1e-9:.3f} s); sorted")
    return t, np.argsort(t, kind="stable")


def read_carmen(path: str | Path) -> Survey:
    p = Path(path)
    skips = SkipLog(str(p))
    params: dict[str, str] = {}
    lasers: dict[str, _Stream] = {}
    kinds: dict[str, str] = {}
    odom_t: list[int | None] = []
    odom: list[tuple[float, float, float, float, float]] = []
    odom_lines: list[int] = []
    laser_odom: list[tuple[float, float, float]] = []  # FLASER/RLASER's own odometry pose, for logs without ODOM
    damage: list[str] = []
    for line_no, line in iter_lines(p, damage):
        tokens = line.split()
        if not tokens or tokens[0].startswith("#"):
            continue
        kind = tokens[0]
        try:
            if kind == "PARAM":
                if len(tokens) < 3:
                    raise ValueError("PARAM needs a name and a value")
                params[tokens[1]] = tokens[2]
            elif kind == "ODOM":
                if len(tokens) < 7:
                    raise ValueError(f"ODOM needs 6 values (x y theta tv rv accel), has {len(tokens) - 1}")
                v = _floats(tokens[1:6], "ODOM")
                odom_t.append(_trailing_time(tokens[7:]))
                odom.append((v[0], v[1], v[2], v[3], v[4]))
                odom_lines.append(line_no)
            elif kind in ("FLASER", "RLASER"):
                n = int(tokens[1])
                if n <= 0 or len(tokens) < 2 + n + 6:
                    raise ValueError(f"{kind} with {n} readings needs {n + 6} values, has {len(tokens) - 2}")
                ranges = _floats(tokens[2:2 + n], kind)
                poses = _floats(tokens[2 + n:2 + n + 6], kind)   # laser x y theta, odometry x y theta
                t = _trailing_time(tokens[2 + n + 6:])
                _add(lasers, kinds, kind, t, ranges, None, line_no)
                if kind == "FLASER":
                    laser_odom.append((poses[3], poses[4], poses[5]))
            elif kind.startswith("ROBOTLASER") or kind.startswith("RAWLASER"):
                if kind not in LASER_KINDS:
                    raise ValueError(f"unknown laser message {kind}")
                head = _floats(tokens[1:8], kind)
                n = int(tokens[8])
                ranges = _floats(tokens[9:9 + n], kind)
                n_rem = int(tokens[9 + n])
                after = 10 + n + n_rem
                if kind.startswith("ROBOTLASER"):
                    after += 11  # laser pose, robot pose, tv, rv, two safety distances, turn axis
                if len(tokens) < after or len(ranges) != n:
                    raise ValueError(f"{kind} is cut short: {len(tokens)} fields, needs at least {after}")
                t = _trailing_time(tokens[after:])
                _add(lasers, kinds, kind, t, ranges, (head[1], head[2], head[3], head[4]), line_no)
            else:
                skips.ignore(kind)
        except (ValueError, IndexError) as err:
            skips.skip(line_no, str(err) if str(err) else "malformed")
    if not lasers and not odom:
        raise skips.read_error("no laser scans or odometry found; not a CARMEN log")
    warnings: list[str] = list(damage)
    flaser = "front" in lasers and len(laser_odom) == len(lasers["front"].rows) and kinds["front"] == "FLASER"
    odom_records = len(odom)
    if flaser and not odom:   # MIT CSAIL: no ODOM lines; the odometry is only in each FLASER line
        odom_t, odom_lines, odom = _scan_odometry(lasers["front"], laser_odom)
    if _clock_is_broken(lasers, odom_t, odom_lines):
        # rebuilt from the ODOM lines' cadence where there are some (the scans alone would make the
        # Infinite Corridor's 1.9 km a 97 s drive)
        front_odom = laser_odom if "front" in lasers and len(laser_odom) == len(lasers["front"].rows) else None
        _file_order_clock(lasers, odom_t, odom_lines, odom, params, warnings, front_odom)
    if flaser:
        # Each FLASER line carries the robot's odometry at that scan: the pose the scan was taken from,
        # whatever the logger's stamps say. The ODOM lines are placed between scans only by those
        # stamps, and a bursty logger gets them wrong: on the Intel log (a third of its scan intervals
        # under a quarter of the median), ODOM interpolated at the scans swings +-20 degrees between
        # neighbouring scans where the FLASER fields turn smoothly. Over six start offsets, Intel's ATE
        # median 0.149 -> 0.125 m and yaw RMSE 3.75 -> 1.07 degrees with these. Where they run late on
        # the scan (ACES, 0.04 s), the localiser reads that from a first pass (odometry_clock.py).
        said = f"the {odom_records} ODOM lines are not used" if odom_records else "no ODOM lines"
        odom_t, odom_lines, odom = _scan_odometry(lasers["front"], laser_odom)
        warnings.append(f"odometry: taken from the {len(odom)} FLASER lines' odometry fields, at each scan ({said})")
    horizontal = None
    rig_h = None
    for sensor, stream in sorted(lasers.items(), key=lambda kv: kv[0] != "front"):
        n_beams = {len(r) for r in stream.rows}
        if len(n_beams) > 1:
            common = max(n_beams, key=lambda b: sum(len(r) == b for r in stream.rows))
            keep = [k for k, r in enumerate(stream.rows) if len(r) == common]
            warnings.append(f"{sensor} laser: scans with {sorted(n_beams)} beams; kept the {len(keep)} with {common}")
            stream.rows = [stream.rows[k] for k in keep]
            stream.stamps = [stream.stamps[k] for k in keep]
        spec = _spec_for(kinds[sensor], len(stream.rows[0]), stream.geometry, params)
        ns, order = _to_ns(stream.stamps, f"{sensor} laser", warnings)
        with np.errstate(over="ignore"):   # a damaged range past float32 is inf: beyond max range, no return
            ranges = np.stack(stream.rows)[order].astype(np.float32)
        ranges[ranges >= spec.range_max_m - 1e-6] = np.inf
        ranges[ranges <= 0] = np.nan
        if horizontal is None:
            horizontal = LaserScans("horizontal", spec, ns[order], ranges)
            offset = _num(params, f"robot_{sensor}laser_offset", 0.0, -10, 10)
            yaw = math.pi if sensor == "rear" else 0.0
            rig_h = LaserMount("horizontal", spec, mount_matrix((offset, 0.0, 0.0), (0.0, 0.0, yaw)))
        else:
            warnings.append(f"{sensor} laser: {len(ranges)} scans not used (navgis takes one horizontal laser)")
    pose_odometry = None
    if odom:
        a = np.array(odom)
        ns, order = _to_ns(odom_t, "odometry", warnings)
        a = a[order]
        pose_odometry = PoseOdometry(ns[order], a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4])
    rig = Rig(name=f"CARMEN log {p.name}", horizontal=rig_h, inclined=None)
    provenance = {"format": "carmen", "source": str(p), "params": params, "warnings": warnings, **skips.as_dict()}
    return Survey(rig, horizontal, None, NmeaLog(np.zeros(0, np.int64), ()), GpsFixes.empty(), None, provenance,
                  pose_odometry)


def _scan_odometry(front: _Stream, poses: list[tuple[float, float, float]]
                   ) -> tuple[list[int | None], list[int], list[tuple[float, float, float, float, float]]]:
    """The FLASER lines' own odometry fields as the odometry stream: at the scans' times and lines."""
    return list(front.stamps), list(front.lines), [(x, y, th, 0.0, 0.0) for x, y, th in poses]


def _clock_is_broken(lasers: dict[str, _Stream], odom_t: list[int | None], odom_lines: list[int]) -> bool:
    """Whether the log's clock cannot order its records: all zero (Freiburg campus), stuck at one
    value (a 32-bit time printed with %g: 4.29497e+09), or running backwards (the Infinite
    Corridor's first stamps). A few records out of order (the Intel log's 631 in 40,000) are not."""
    if lasers:   # the scans' clock is what places them; odometry with zero times is filled as before
        by_line = {ln: t for st in lasers.values() for ln, t in zip(st.lines, st.stamps)}
    else:
        by_line = dict(zip(odom_lines, odom_t))
    t = np.array([-1 if by_line[ln] is None else by_line[ln] for ln in sorted(by_line)], dtype=np.int64)
    if len(t) < 3:
        return False
    d = np.diff(t)
    not_forward = float(np.mean(d <= 0))
    return not_forward > 0.2 or (t <= 0).mean() > 0.5


def _cadence_s(stamps: list[int | None], steps_m: np.ndarray, params: dict[str, str]) -> tuple[float, str]:
    """Seconds between odometry records: from what the clock got right where it moved in small
    steps, else from the robot's top speed (PARAM robot_max_t_vel), else CARMEN's usual 20 Hz."""
    t = np.array([0 if v is None else v for v in stamps], dtype=np.float64) * 1e-9
    d = np.abs(np.diff(t))
    small = d[(d > 1e-4) & (d < 1.0)]
    if len(small) >= 5:
        return float(np.median(small)), f"the clock's own steps where it ran ({len(small)} of them)"
    v = _num(params, "robot_max_t_vel", 0.0, 0.0, 100.0)
    moving = steps_m[steps_m > 1e-4]
    if v > 0 and len(moving):
        return float(np.percentile(moving, 95) / v), f"the 95th percentile odometry step at robot_max_t_vel {v:g} m/s"
    return 0.05, "CARMEN's usual 20 Hz odometry (the log says nothing of its rate)"


def _file_order_clock(lasers: dict[str, _Stream], odom_t: list[int | None], odom_lines: list[int],
                      odom: list[tuple[float, float, float, float, float]], params: dict[str, str],
                      warnings: list[str], front_odom: list[tuple[float, float, float]] | None = None) -> None:
    """Replace every stamp by one made from file order, in place. CARMEN's logger writes records as
    they arrive, so the file order is the time order: each odometry record is one cadence on from
    the one before, and the scans between two odometry records share that interval evenly."""
    if odom:
        xy = np.array([(o[0], o[1]) for o in odom])
        steps = np.hypot(*np.diff(xy, axis=0).T) if len(xy) > 1 else np.zeros(0)
        dt, why = _cadence_s(odom_t, steps, params)
        ticks = sorted(odom_lines)
        tick_of = {ln: k for k, ln in enumerate(ticks)}
        for k, ln in enumerate(odom_lines):
            odom_t[k] = int(round(tick_of[ln] * dt * 1e9))
        for st in lasers.values():
            where = np.searchsorted(np.array(ticks), np.array(st.lines))   # odometry records before each scan
            # scans between the same two odometry records share that interval evenly
            first = np.searchsorted(where, where, side="left")
            count = np.searchsorted(where, where, side="right") - first
            share = (np.arange(len(where)) - first + 1) / (count + 1)
            at = np.maximum(where - 1 + share, 0.0)
            if st is lasers.get("front") and front_odom is not None:
                # A scan whose own odometry fields are an odometry record's pose (CARMEN's corrected
                # logs write that record right beside it) was taken at that record's time.
                order = np.argsort(odom_lines)
                pose = np.array([odom[k][:3] for k in order])
                mine = np.array(front_odom)
                for c in (where, where - 1):
                    inside = (c >= 0) & (c < len(pose))
                    same = np.zeros(len(where), dtype=bool)
                    same[inside] = np.all(np.abs(pose[c[inside]] - mine[inside]) < 1e-9, axis=1)
                    at = np.where(same, c, at)
            st.stamps = [int(round(a * dt * 1e9)) for a in at]
        warnings.append(f"clock: the log's timestamps cannot order it (zero, constant or running backwards); "
                        f"times rebuilt from the file's order, {dt * 1000:.1f} ms per odometry record "
                        f"(from {why})")
        return
    for st in lasers.values():
        period = _num(params, "laser_front_laser_period", 0.2, 1e-3, 10.0)
        st.stamps = [int(round(k * period * 1e9)) for k in range(len(st.stamps))]
    warnings.append("clock: the log's timestamps cannot order it; scans spaced 0.2 s apart in file order")


def _add(lasers: dict[str, _Stream], kinds: dict[str, str], kind: str, t: int | None, ranges: np.ndarray,
         geometry: tuple[float, float, float, float] | None, line_no: int) -> None:
    sensor = LASER_KINDS[kind]
    stream = lasers.setdefault(sensor, _Stream())
    kinds.setdefault(sensor, kind)
    if geometry is not None and stream.geometry is None:
        stream.geometry = geometry
    stream.stamps.append(t)
    stream.rows.append(ranges)
    stream.lines.append(line_no)

