"""What the app's small dialogs share: a form, a line saying what is wrong with it, OK and Cancel."""

from __future__ import annotations

from PySide6.QtWidgets import QDialog, QDialogButtonBox, QFormLayout, QLabel, QVBoxLayout


def problem_label() -> QLabel:
    label = QLabel("")
    label.setStyleSheet("color: #b00;")
    label.setWordWrap(True)
    return label


def lay_out(dialog: QDialog, form: QFormLayout, problem: QLabel) -> None:
    """The form, the problem line under it and OK/Cancel (OK runs the dialog's own accept, which checks)."""
    buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel)
    buttons.accepted.connect(dialog.accept)
    buttons.rejected.connect(dialog.reject)
    lay = QVBoxLayout(dialog)
    lay.addLayout(form)
    lay.addWidget(problem)
    lay.addWidget(buttons)
