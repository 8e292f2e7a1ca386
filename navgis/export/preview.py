"""A PNG picture of the map in the projected CRS (metres east/north of the survey origin)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import shapely

from ..geometry.georef import local_to_projected
from ..model import Georeference, GpsFixes, MapLayers, Trajectory
from .atomic import atomic_path


def _fill(ax, geom: shapely.Geometry, g: Georeference, **kw) -> None:
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path as MplPath

    for poly in shapely.get_parts(geom):
        if poly.is_empty or poly.geom_type != "Polygon":
            continue
        if "label" in kw and kw["label"] is None:
            kw.pop("label")
        rings = [poly.exterior, *poly.interiors]
        verts, codes = [], []
        for ring in rings:
            xy = local_to_projected(np.asarray(ring.coords)[:, :2], g)
            verts.append(xy)
            codes += [MplPath.MOVETO] + [MplPath.LINETO] * (len(xy) - 2) + [MplPath.CLOSEPOLY]
        ax.add_patch(PathPatch(MplPath(np.concatenate(verts), codes), **kw))
        kw["label"] = None  # one legend entry per layer, not per part


Reference = tuple[shapely.Geometry, shapely.Geometry]


def write_preview(path: str | Path, layers: MapLayers, trajectory: Trajectory, gps: GpsFixes, g: Georeference,
                  title: str, overwrite: bool = True, reference: Reference | None = None) -> Path:
    """Draw the map; `reference` = (true obstacle outlines, true path), both in lon/lat, drawn on top."""
    return write_panels(path, [MapPanel(layers, trajectory, gps, g, title)], overwrite, reference)


@dataclass(frozen=True, eq=False)
class MapPanel:
    layers: MapLayers
    trajectory: Trajectory
    gps: GpsFixes
    georef: Georeference
    title: str
    paths: tuple[tuple[np.ndarray, str, str], ...] = ()          # more paths: (local xy, #rrggbb, label)
    changes: tuple[tuple[shapely.Geometry, str], ...] = ()       # (outline, "appeared" or "disappeared")


def write_panels(path: str | Path, panels: list[MapPanel], overwrite: bool = True, reference: Reference | None = None,
                 suptitle: str | None = None) -> Path:
    """Maps side by side on shared axes, in the first panel's projected frame (so that what differs
    between them is where each method put things)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(panels), figsize=(10 * len(panels), 7), dpi=110, sharex=True, sharey=True,
                             squeeze=False)
    frame = panels[0].georef
    for ax, panel in zip(axes[0], panels):
        _draw(ax, panel, frame, reference)
    if suptitle:
        fig.suptitle(suptitle, fontsize=13)
    target = Path(path)
    with atomic_path(target, overwrite) as tmp:
        fig.savefig(tmp, format="png", bbox_inches="tight")
    plt.close(fig)
    return target


def _draw(ax, panel: MapPanel, frame: Georeference, reference: Reference | None) -> None:
    """One map on `ax`, in the projected frame of `frame` (the panel's own georeference places it)."""
    from pyproj import Transformer

    layers, trajectory, gps, g = panel.layers, panel.trajectory, panel.gps, _in_frame(panel.georef, frame)
    _fill(ax, layers.coverage, g, facecolor="#d9d9d9", edgecolor="none", label="laser coverage")
    _fill(ax, layers.navigable, g, facecolor="#7ccf7c", edgecolor="#2e8b2e", lw=0.4, label="navigable")
    for ob in layers.obstacles:
        colour = "#d62728" if ob.kind == "positive" else "#8b008b"
        _fill(ax, ob.polygon, g, facecolor=colour, edgecolor=colour, lw=0.6)
    if len(trajectory):
        xy = local_to_projected(trajectory.xyz_m[:, :2], g)
        ax.plot(xy[:, 0], xy[:, 1], color="#1f4fff", lw=1.2, label="trajectory")
    for xy, colour, label in panel.paths:
        en = local_to_projected(xy, g)
        ax.plot(en[:, 0], en[:, 1], color=colour, lw=1.0, label=label)
    for poly, change in panel.changes:
        gold = change == "appeared"
        _fill(ax, shapely.buffer(poly, 0.25), g, facecolor="none", edgecolor="#ffb000" if gold else "#00bcd4",
              lw=2.0, ls="-" if gold else "--", label=change)
    to_en = Transformer.from_crs("EPSG:4326", frame.projected_crs, always_xy=True)
    if len(gps):
        e, n = to_en.transform(gps.lon_deg, gps.lat_deg)
        ax.scatter(e, n, s=8, color="#e6b800", zorder=5, label="GPS fixes")
    if reference is not None:
        outlines, true_path = reference
        first = True
        for part in shapely.get_parts(outlines):
            for ring in [part.exterior, *part.interiors]:
                e, n = to_en.transform(*np.asarray(ring.coords).T)
                ax.plot(e, n, color="black", lw=0.7, label="true obstacles" if first else None)
                first = False
        e, n = to_en.transform(*np.asarray(true_path.coords).T)
        ax.plot(e, n, color="black", lw=0.8, ls="--", label="true path")
    from matplotlib.patches import Patch

    handles, labels = ax.get_legend_handles_labels()
    handles = list(dict(zip(labels, handles)).values())   # one entry per label (changes come many at a time)
    handles += [Patch(color="#d62728", label="obstacle"), Patch(color="#8b008b", label="negative obstacle")]
    ax.legend(handles=handles, loc="best", fontsize=8)
    ax.set_aspect("equal")
    ax.autoscale_view()
    if frame.crs is not None:   # a projected CRS of its own (a campus's UTM zone): its eastings and northings
        ax.ticklabel_format(useOffset=False, style="plain")
        ax.set_xlabel(f"easting, {frame.crs} (m)")
        ax.set_ylabel("northing (m)")
    else:
        ax.set_xlabel(f"east of {frame.origin_lat_deg:.5f}, {frame.origin_lon_deg:.5f} (m)")
        ax.set_ylabel("north (m)")
    ax.set_title(panel.title)
    ax.grid(True, lw=0.3, alpha=0.5)


def _in_frame(g: Georeference, frame: Georeference) -> Georeference:
    """`g` re-expressed on `frame`'s tangent plane (the same places, another plane's origin)."""
    if g.projected_crs == frame.projected_crs:
        return g
    from pyproj import Transformer

    lon, lat = Transformer.from_crs(g.projected_crs, "EPSG:4326", always_xy=True).transform(g.offset_e_m, g.offset_n_m)
    e, n = Transformer.from_crs("EPSG:4326", frame.projected_crs, always_xy=True).transform(lon, lat)
    # Two tangent planes a few metres apart differ in rotation by micro-degrees: ignored for a picture.
    return replace(g, origin_lat_deg=frame.origin_lat_deg, origin_lon_deg=frame.origin_lon_deg, crs=frame.crs,
                   offset_e_m=float(e), offset_n_m=float(n))
