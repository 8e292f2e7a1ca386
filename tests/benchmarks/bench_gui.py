"""Alignment preview in the app: moving the survey by gamma/offset and repainting the map,
against rebuilding the map from the layers (the way a preview would be drawn without item
transforms), on the demo survey, offscreen, in the same run.

    QT_QPA_PLATFORM=offscreen python tests/benchmarks/bench_gui.py [--runs 20]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=20)
    args = ap.parse_args()
    from PySide6.QtWidgets import QApplication

    from navgis.formats.survey_mcap import write_survey
    from navgis.gui.app import MainWindow
    from navgis.sim.simulate import SimOptions, simulate

    app = QApplication.instance() or QApplication([])
    path = Path(tempfile.mkdtemp(prefix="navgis-bench-gui-")) / "demo.mcap"
    write_survey(simulate(SimOptions(scene="plaza", seed=0))[0], path)
    w = MainWindow()
    w.resize(1400, 800)
    w.show()
    w.open_survey(path)
    w.process()
    while w.result is None or w.busy:
        app.processEvents()
        time.sleep(0.01)
    r = w.result

    def repaint() -> None:
        app.processEvents()
        w.map_view.plot.grab()  # render the plot now, as the screen would

    def preview(k: int) -> float:
        t = time.perf_counter()
        w.alignment.gamma.setValue(r.georef.gamma_deg + (k % 5) * 0.5)
        repaint()
        return time.perf_counter() - t

    def rebuild(k: int) -> float:
        t = time.perf_counter()
        w.map_view.show_result(r.layers, r.trajectory, w.survey.gps, w.result.georef)
        repaint()
        return time.perf_counter() - t

    preview(0), rebuild(0)
    p = [preview(k + 1) for k in range(args.runs)]
    b = [rebuild(k) for k in range(args.runs)]
    print(json.dumps({"alignment_preview_ms": round(1e3 * statistics.median(p), 2),
                      "rebuild_map_ms": round(1e3 * statistics.median(b), 2),
                      "speedup": round(statistics.median(b) / statistics.median(p), 1),
                      "obstacles": len(r.layers.obstacles)}, indent=2))
    w.close()


if __name__ == "__main__":
    main()
