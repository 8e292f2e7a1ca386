"""Process a survey from Python with the same functions the CLI and GUI call.

    python examples/process_survey.py SURVEY.mcap OUT_DIR [KEY=VALUE ...]

Writes OUT_DIR/map.gpkg, map.kmz and map.png, and prints a summary of the layers.
"""

import sys
from pathlib import Path

from navgis import pipeline
from navgis.config import load_config
from navgis.formats.survey_mcap import read_survey


def main(survey_path: str, out_dir: str, *overrides: str) -> None:
    config = load_config(None, list(overrides))
    survey = read_survey(survey_path)
    result = pipeline.run(survey, config, progress=lambda stage, f: print(f"{stage}...", file=sys.stderr) if f == 0 else None)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pipeline.export(result, survey, [out / "map.gpkg", out / "map.kmz", out / "map.png"])
    layers = result.layers
    print(f"{survey.summary()}")
    print(f"{len(layers.obstacles)} obstacles, {layers.navigable.area:.0f} m2 navigable of {layers.coverage.area:.0f} m2 seen")
    print(f"georeference: {result.georef.method}, gamma {result.georef.gamma_deg:.2f} deg")


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    main(*sys.argv[1:])
