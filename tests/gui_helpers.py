"""What the app's tests share: a real window with a survey opened and processed."""


def processed_window(qtbot, survey=None, project=None, timeout_ms: int = 120_000):  # noqa: ANN001, ANN201
    from navgis.gui.app import MainWindow

    w = MainWindow()
    qtbot.addWidget(w)
    if project is not None:
        assert w.open_project(project)
    else:
        assert w.open_survey(survey)
        w.process()
    qtbot.waitUntil(lambda: w.result is not None and not w.busy, timeout=timeout_ms)
    return w
