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


def mouse_drag(qtbot, view, item, to_xy) -> None:  # noqa: ANN001
    """A real mouse drag (press, moves, release) on a map view's viewport, from `item` (a handle) to the
    map point `to_xy` (east, north)."""
    from PySide6.QtCore import QPoint, QPointF, Qt
    from PySide6.QtTest import QTest

    vb = view.plot.getPlotItem().getViewBox()
    gv = view.plot
    qtbot.wait(50)  # let the scene take the handles' new places

    def widget_point(xy):  # noqa: ANN001, ANN202
        return gv.mapFromScene(vb.mapViewToScene(QPointF(*xy)))

    start, end = widget_point(tuple(item.pos())), widget_point(to_xy)
    vp = gv.viewport()
    QTest.mousePress(vp, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, start)
    for k in range(1, 11):
        QTest.mouseMove(vp, QPoint(start.x() + (end.x() - start.x()) * k // 10, start.y() + (end.y() - start.y()) * k // 10))
        qtbot.wait(5)
    QTest.mouseRelease(vp, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, end)
    qtbot.wait(20)
