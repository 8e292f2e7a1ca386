"""Byte-level fuzzing of every reader navgis has, each input in a process of its own.

Seeds are real files of every format (a survey MCAP, ROS 1 / ROS 2 sqlite3 / bare MCAP bags, CARMEN and
NMEA logs from the shared data, PCD/PLY/LAS/LAZ/XYZ clouds, a config, a project, a control-point CSV).
Each mutation (flipped bytes, cuts, insertions, deletions, zeroed blocks, garbage before or after,
truncation at chunk boundaries) is read in a forked child, so that what a reader does to its process
is measured and contained:

- the outcome must be a result, or a NavgisError whose message names the file (else "internal");
- a child that is still reading after `timeout_s` is killed ("hang"); one killed by a signal is a "crash";
- its peak memory (the child's maxrss from wait4, less the parent's RSS when it forked) must stay below
  2x the input's size + 200 MB ("memory").

`python tests/fuzzing.py --total 100000` runs the long campaign over both cores (make bench);
tests/test_fuzz.py runs a short one in make test.
"""

from __future__ import annotations

import argparse
import bz2
import json
import os
import random
import select
import signal
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"
MEMORY_SLACK = 200 * 2**20


# --- seeds -------------------------------------------------------------------------------------------------

def _cloud_seeds(d: Path) -> dict[str, Path]:
    import laspy
    import numpy as np
    import open3d as o3d
    from pyproj import CRS

    rng = np.random.default_rng(0)
    xyz = np.column_stack([rng.uniform(0, 20, 3000), rng.uniform(0, 20, 3000), rng.normal(0, 0.05, 3000)])
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    out = {}
    for name, ascii_ in (("cloud-ascii.pcd", True), ("cloud-binary.pcd", False), ("cloud.ply", False)):
        o3d.io.write_point_cloud(str(d / name), pc, write_ascii=ascii_)
        out[name] = d / name
    for suffix in ("las", "laz"):
        header = laspy.LasHeader(point_format=6, version="1.4")
        header.offsets, header.scales = [500000.0, 4500000.0, 0.0], [0.001] * 3
        header.add_crs(CRS.from_epsg(32629))
        las = laspy.LasData(header)
        las.x, las.y, las.z = xyz[:, 0] + 500000.0, xyz[:, 1] + 4500000.0, xyz[:, 2]
        las.classification = np.where(xyz[:, 2] < 0.05, 2, 1).astype(np.uint8)
        las.write(d / f"cloud.{suffix}")
        out[f"cloud.{suffix}"] = d / f"cloud.{suffix}"
    np.savetxt(d / "cloud.xyz", xyz[:500], fmt="%.3f")
    out["cloud.xyz"] = d / "cloud.xyz"
    return out


def make_seeds(d: Path, shared_data: Path | None = SHARED_DATA) -> dict[str, Path]:
    """One real file of every format navgis reads, written into `d`."""
    from navgis.config import NavgisConfig
    from navgis.formats.rosbag import write_bag
    from navgis.formats.survey_mcap import write_survey
    from navgis.project import save_project
    from navgis.sim.simulate import SimOptions, simulate

    d.mkdir(parents=True, exist_ok=True)
    s, _ = simulate(SimOptions(scene="plaza", seed=1, duration_s=2.0))
    out = {"survey.mcap": write_survey(s, d / "survey.mcap"),
           "ros1.bag": write_bag(s, d / "ros1.bag", "ros1"),
           "bare.mcap": next(write_bag(s, d / "bare", "mcap").glob("*.mcap")),
           "ros2.db3": next(write_bag(s, d / "ros2", "sqlite3").glob("*.db3"))}
    if shared_data is not None and shared_data.is_dir():
        (d / "log.clf").write_bytes(b"".join(bz2.open(shared_data / "carmen" / "intel.clf.bz2").readlines()[:300]))
        (d / "gps.nmea").write_bytes(sorted(shared_data.rglob("*.log"))[0].read_bytes()[:20000])
        out["log.clf"], out["gps.nmea"] = d / "log.clf", d / "gps.nmea"
    out.update(_cloud_seeds(d))
    (d / "config.toml").write_text('[localisation]\nmethod = "dead-reckoning"\n[vehicle]\nwidth_m = 0.9\n'
                                   '[georef]\nmethod = "first-fix"\ncontrol_points = [{ name = "a", x_m = 1.0, '
                                   'y_m = 2.0, lon_deg = -8.65, lat_deg = 40.63 }]\n')
    out["config.toml"] = d / "config.toml"
    out["project.toml"] = save_project(d / "project.toml", out["survey.mcap"].resolve(), NavgisConfig())
    (d / "points.csv").write_text("name,x_m,y_m,lon_deg,lat_deg\npost 1,1.5,2.0,-8.6590,40.6300\n"
                                  "post 2,10.25,-3.0,-8.6588,40.6301\nbench,4.0,8.5,-8.6589,40.6302\n")
    out["points.csv"] = d / "points.csv"
    return out


def _read_points(p: Path) -> object:
    from navgis.config import load_config
    from navgis.formats.control_points import read_control_points

    return load_config(None, [f"georef.control_points={read_control_points(p)}"])


def readers() -> dict[str, Callable[[Path], object]]:
    """Which navgis entry point reads each seed (what the CLI calls for such a file)."""
    from navgis.config import load_config
    from navgis.formats.detect import open_survey
    from navgis.formats.pointcloud import read_cloud
    from navgis.project import load_project

    survey = {k: open_survey for k in ("survey.mcap", "ros1.bag", "bare.mcap", "ros2.db3", "log.clf", "gps.nmea")}
    clouds = {k: read_cloud for k in ("cloud-ascii.pcd", "cloud-binary.pcd", "cloud.ply", "cloud.las", "cloud.laz",
                                      "cloud.xyz")}
    return {**survey, **clouds, "config.toml": load_config, "project.toml": load_project, "points.csv": _read_points}


# --- mutations ---------------------------------------------------------------------------------------------

def chunk_boundaries(name: str, path: Path) -> list[int]:
    """Byte offsets where a container's chunks start and end (MCAP from its summary, ROS 1 from its records)."""
    if name == "survey.mcap" or name == "bare.mcap":
        from mcap.reader import make_reader

        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
        idx = summary.chunk_indexes if summary else []
        return sorted({c.chunk_start_offset for c in idx} | {c.chunk_start_offset + c.chunk_length for c in idx})
    if name == "ros1.bag":
        from navgis.formats.ros1_salvage import MAGIC, _records

        data = path.read_bytes()
        return [len(MAGIC) + end for _, _, end in _records(data[len(MAGIC):], len(data) - len(MAGIC))]
    return []


def mutate(data: bytes, rng: random.Random) -> bytes:
    b = bytearray(data)
    for _ in range(rng.choice([1, 2, 5, 20])):
        i = rng.randrange(len(b)) if b else 0
        op = rng.random()
        if op < 0.4 and b:
            b[i] = rng.randrange(256)
        elif op < 0.55:
            del b[i:i + rng.randrange(1, 64)]
        elif op < 0.7:
            b[i:i] = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 16)))
        elif op < 0.8:
            n = rng.choice([512, 4096])
            b[i:i + n] = bytes(len(b[i:i + n]))            # a zeroed block, as a bad sector reads
        elif op < 0.85:
            b[0:0] = rng.randbytes(rng.choice([1, 17, 4096]))  # garbage before
        elif op < 0.9:
            b.extend(rng.randbytes(rng.choice([1, 17, 4096])))  # garbage after
        else:
            del b[i:]
    return bytes(b)


def inputs(name: str, seed_path: Path, n: int, seed: int):
    """`n` mutations of one seed: first cuts at every chunk boundary (seed 0 only), then random ones."""
    data = seed_path.read_bytes()
    if seed == 0:
        for cut in chunk_boundaries(name, seed_path)[:n]:
            yield f"cut at byte {cut}", data[:cut]
            n -= 1
    rng = random.Random(f"{name}:{seed}")
    for k in range(n):
        yield f"seed {seed} mutation {k}", mutate(data, rng)


# --- isolation ---------------------------------------------------------------------------------------------

def _status_kb(field: str) -> int:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith(field))


def _child(read: Callable[[Path], object], target: Path, w: int) -> None:
    from navgis.errors import NavgisError

    import faulthandler

    faulthandler.disable()  # a crash is the verdict, not a page of tracebacks in the test log
    # A forked child maps its parent's file-backed pages lazily: its peak is measured from its own start.
    os.write(w, f"{_status_kb('VmRSS:')}\n".encode())
    try:
        read(target)
        verdict = "ok"
    except NavgisError as err:
        verdict = "error" if (str(target) in str(err) or target.name in str(err)) else f"unnamed: {str(err)[:300]}"
    except BaseException as err:  # noqa: BLE001 - what fuzzing looks for
        import traceback

        where = traceback.extract_tb(err.__traceback__)[-1]
        verdict = f"internal: {type(err).__name__}: {str(err)[:300]} ({Path(where.filename).name}:{where.lineno})"
    os.write(w, verdict.encode("utf-8", "replace")[:4000])
    os._exit(0)


def run_one(read: Callable[[Path], object], target: Path, timeout_s: float) -> tuple[str, int]:
    """(verdict, peak memory growth in bytes) of reading `target` in a forked child."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(r)
        _child(read, target, w)
    os.close(w)
    got = b""
    deadline = time.monotonic() + timeout_s
    while True:
        ready, _, _ = select.select([r], [], [], max(0.0, deadline - time.monotonic()))
        chunk = os.read(r, 4096) if ready else None
        if not chunk:
            break
        got += chunk
    os.close(r)
    start_kb, _, verdict = got.decode("utf-8", "replace").partition("\n")
    if chunk is None:
        verdict = "hang"
    if verdict == "hang":
        os.kill(pid, signal.SIGKILL)
    _, status, usage = os.wait4(pid, 0)
    if verdict == "" and os.WIFSIGNALED(status):
        verdict = f"crash: signal {os.WTERMSIG(status)}"
    before = int(start_kb) * 1024 if start_kb.isdigit() else 0
    return verdict, max(0, usage.ru_maxrss * 1024 - before)


def campaign(seeds_dir: Path, name: str, n: int, seed: int, timeout_s: float = 30.0) -> dict:
    """Outcomes of `n` mutations of one seed, with every failure and the worst memory growth."""
    read = readers()[name]
    seed_path = seeds_dir / name if (seeds_dir / name).exists() else next(seeds_dir.rglob(name))
    counts: Counter[str] = Counter()
    failures: list[str] = []
    worst = 0
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="navgis-fuzz-") as tmp:
        target = Path(tmp) / f"m_{name}"
        for label, data in inputs(name, seed_path, n, seed):
            target.write_bytes(data)
            verdict, grown = run_one(read, target, timeout_s)
            kind = verdict.split(":")[0]
            if grown > 2 * len(data) + MEMORY_SLACK:
                kind, verdict = "memory", f"memory: {grown / 2**20:.0f} MB for a {len(data):,}-byte input"
            counts[kind] += 1
            worst = max(worst, grown)
            if kind not in ("ok", "error"):
                failures.append(f"{name}, {label}: {verdict}")
    return {"name": name, "seed": seed, "n": n, "counts": dict(counts), "failures": failures[:20],
            "worst_memory_mb": worst / 2**20, "seconds": time.perf_counter() - t0}


def _job(args: tuple[str, str, int, int]) -> dict:
    seeds_dir, name, n, seed = args
    return campaign(Path(seeds_dir), name, n, seed)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--total", type=int, default=100_000, help="mutated inputs over all readers")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--per-job", type=int, default=500)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="navgis-fuzz-seeds-") as tmp:
        seeds = make_seeds(Path(tmp))
        names = sorted(seeds)
        per_name = -(-args.total // len(names))
        jobs = [(tmp, name, min(args.per_job, per_name - k * args.per_job), k)
                for name in names for k in range(-(-per_name // args.per_job))]
        totals: dict[str, Counter] = {name: Counter() for name in names}
        worst: dict[str, float] = dict.fromkeys(names, 0.0)
        failures: list[str] = []
        t0 = time.perf_counter()
        with ProcessPoolExecutor(args.workers) as pool:
            for res in pool.map(_job, jobs):
                totals[res["name"]].update(res["counts"])
                worst[res["name"]] = max(worst[res["name"]], res["worst_memory_mb"])
                failures += res["failures"]
        print(f"| reader | inputs | read | navgis error | internal | unnamed | hang | crash | memory | worst memory |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        for name in names:
            c = totals[name]
            print(f"| {name} | {sum(c.values()):,} | {c['ok']:,} | {c['error']:,} | {c['internal']} | {c['unnamed']} | "
                  f"{c['hang']} | {c['crash']} | {c['memory']} | {worst[name]:.0f} MB |")
        all_ = sum((totals[n] for n in names), Counter())
        print(f"{sum(all_.values()):,} inputs in {time.perf_counter() - t0:.0f} s; "
              f"{len(failures)} failures" + "".join(f"\n  {f}" for f in failures[:50]))
        print(json.dumps({"inputs": sum(all_.values()), "failures": len(failures)}))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.path.insert(0, str(REPO))
    sys.exit(main())
