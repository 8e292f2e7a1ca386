"""The capture panel: record a survey from the lasers and the GPS with live status per stream.

The recorder (navgis.capture, the same code as `navgis capture`) runs in a Python thread: its
own threads only wait on serial ports and the disk, which release the GIL. Its status comes
back through a queue that a timer drains, as the processing worker's does, so Qt is touched
only from the UI thread. When the recording stops, the survey is offered to the window.
"""

from __future__ import annotations

import queue
import threading
from pathlib import Path

from PySide6.QtCore import QTimer, Signal
from PySide6.QtWidgets import QFormLayout, QLabel, QLineEdit, QPushButton, QVBoxLayout, QWidget

from ..errors import NavgisError

ROLES = ("horizontal", "inclined", "gps")


class CapturePanel(QWidget):
    recorded = Signal(object)   # the Path of the finished survey
    failed = Signal(str)

    def __init__(self) -> None:
        super().__init__()
        self.ports = {r: QLineEdit() for r in ROLES}
        for r, hint in zip(ROLES, ("/dev/ttyACM0 (UTM-30LX)", "/dev/ttyACM1 (URG-04LX)", "/dev/ttyUSB0 (NMEA)")):
            self.ports[r].setPlaceholderText(hint)
        self.output = QLineEdit("survey.mcap")
        self.start_button = QPushButton("Start recording")
        self.stop_button = QPushButton("Stop")
        self.stop_button.setEnabled(False)
        self.start_button.clicked.connect(self.start)
        self.stop_button.clicked.connect(self.stop)
        self.lines = {r: QLabel("–") for r in ROLES}
        self.elapsed = QLabel("")
        form = QFormLayout()
        for r in ROLES:
            form.addRow(f"{r} port", self.ports[r])
        form.addRow("survey file", self.output)
        lay = QVBoxLayout(self)
        lay.addLayout(form)
        lay.addWidget(self.start_button)
        lay.addWidget(self.stop_button)
        for r in ROLES:
            lay.addWidget(self.lines[r])
        lay.addWidget(self.elapsed)
        lay.addStretch(1)
        self._q: queue.Queue = queue.Queue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._poll = QTimer(self)
        self._poll.setInterval(100)
        self._poll.timeout.connect(self._drain)

    @property
    def recording(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> bool:
        from ..capture.recorder import CaptureOptions, Recorder

        if self.recording:
            return False
        ports = {r: (self.ports[r].text().strip() or None) for r in ROLES}
        out = Path(self.output.text().strip() or "survey.mcap")
        try:
            recorder = Recorder(CaptureOptions(out, ports["horizontal"], ports["inclined"], ports["gps"]))
            recorder.connect()  # a missing device is reported now, before anything is recorded
        except NavgisError as err:
            self.elapsed.setText(f"error: {err}")
            self.failed.emit(str(err))
            return False
        self._stop.clear()
        self._out = out

        def work() -> None:
            try:
                summary = recorder.run(self._stop, lambda sts, t: self._q.put(("status", [(s.role, s.line()) for s in sts], t)),
                                       status_every_s=0.5)
                self._q.put(("done", summary))
            except NavgisError as err:
                self._q.put(("failed", str(err)))

        self._thread = threading.Thread(target=work, name="navgis-capture", daemon=True)
        self._thread.start()
        self._poll.start()
        self.start_button.setEnabled(False)
        self.stop_button.setEnabled(True)
        self.elapsed.setText(f"recording to {out}")
        return True

    def stop(self) -> None:
        self._stop.set()

    def _drain(self) -> None:
        while True:
            try:
                kind, *args = self._q.get_nowait()
            except queue.Empty:
                break
            if kind == "status":
                lines, t = args
                for role, line in lines:
                    self.lines[role].setText(line)
                self.elapsed.setText(f"recording to {self._out}: {t:.0f} s")
            elif kind == "done":
                self.elapsed.setText(f"recorded {self._out} ({args[0].get('duration_s', 0):.1f} s)")
                self.recorded.emit(self._out)
            else:
                self.elapsed.setText(f"error: {args[0]}")
                self.failed.emit(args[0])
        if self._thread is not None and not self._thread.is_alive() and self._q.empty():
            self._poll.stop()
            self._thread = None
            self.start_button.setEnabled(True)
            self.stop_button.setEnabled(False)
