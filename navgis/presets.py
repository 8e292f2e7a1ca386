"""Named method sets, as config tables. Kept apart from config.py (no pydantic) so that the
command line can offer them in `--help` without building the config models."""

from __future__ import annotations

from typing import Any

# Named sets of keys that stand for a method as a whole. Every key's default is navgis's own
# method, so the "navgis" preset is the defaults of the keys the others set; "thesis" is the
# originating thesis's pipeline (dead reckoning, one RANSAC plane, the first GPS fix plus a
# two-point gamma, convex hulls), kept so that every improvement can be measured against it.
PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    "navgis": {"localisation": {"method": "scan-matching"}, "terrain": {"method": "grid"}, "georef": {"method": "auto"},
               "polygons": {"hull": "cells"}},
    "thesis": {"localisation": {"method": "dead-reckoning"}, "terrain": {"method": "ransac"},
               "georef": {"method": "first-fix"}, "polygons": {"hull": "convex"}},
}
PRESET_HELP = {
    "navgis": "navgis's own methods (the defaults): scan matching with loop closures, the grid terrain with people "
              "removed and missing ground, obstacles drawn as the cells they fill, the automatic GPS fit",
    "thesis": "the originating thesis's method: dead reckoning, one RANSAC ground plane, convex hulls, the first GPS "
              "fix plus a two-point gamma",
}
