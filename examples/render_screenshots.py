"""Render the README's screenshots from the real app, offscreen.

    QT_QPA_PLATFORM=offscreen python examples/render_screenshots.py SURVEY.mcap resources/
"""

import sys
import time
from pathlib import Path

from PySide6.QtWidgets import QApplication

from navgis.gui.app import MainWindow


def main(survey: str, out_dir: str) -> None:
    app = QApplication.instance() or QApplication(sys.argv[:1])
    w = MainWindow()
    w.resize(1400, 800)
    w.show()
    if not w.open_survey(Path(survey)):
        sys.exit(w.status.text())
    w.process()
    start = time.time()
    while (w.busy or w.result is None) and time.time() - start < 120:
        app.processEvents()
        time.sleep(0.02)
    if w.result is None:
        sys.exit(w.status.text())
    for _ in range(20):
        app.processEvents()
    out = Path(out_dir) / "gui-map.png"
    w.grab().save(str(out))
    print(f"wrote {out}")
    w.views.setCurrentWidget(w.view3d)
    w.view3d.set_view(-70.0, 30.0)
    for _ in range(20):
        app.processEvents()
    out = Path(out_dir) / "gui-3d.png"
    w.grab().save(str(out))
    print(f"wrote {out}")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
