"""A results table for the dock: rows of records, shown rounded, exported to CSV in full."""

from __future__ import annotations

import csv
import math
from pathlib import Path

from magicgui.widgets import Container, PushButton, Table

__all__ = ["ResultsTable", "format_cell"]


def format_cell(value, digits: int = 3) -> str:
    """How a value reads in the table: floats rounded, NaN as "–", booleans as yes/no."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if math.isnan(value):
            return "–"
        return f"{round(value, digits) + 0.0:.{digits}f}"  # + 0.0: no "-0.000"
    return str(value)


class ResultsTable(Container):
    """A read-only table of result records with an **Export CSV…** button.

    Parameters
    ----------
    name : str
        Widget name; also the default CSV file name.
    """

    def __init__(self, name: str = "results"):
        from qtpy.QtWidgets import QStyledItemDelegate

        self.table = Table(name="table")
        self.table.read_only = True
        # show the cells as format_cell wrote them (magicgui's delegate re-formats numbers)
        self.table.native.setItemDelegate(QStyledItemDelegate(self.table.native))
        self.table.native.setMinimumHeight(120)
        self.export_button = PushButton(text="Export CSV…", name="export", enabled=False,
                                        tooltip="Save the table, full precision, as CSV")
        super().__init__(widgets=[self.table, self.export_button], labels=False, name=name)
        self.rows: list[dict] = []
        self.export_button.changed.connect(self._ask_and_export)

    @property
    def columns(self) -> list[str]:
        columns: list[str] = []
        for row in self.rows:
            columns += [key for key in row if key not in columns]
        return columns

    def set_rows(self, rows) -> None:
        """Show `rows` (a list of dicts; keys are the columns, in first-seen order)."""
        self.rows = [dict(row) for row in rows]
        columns = self.columns
        data = [[format_cell(row.get(c, "")) for c in columns] for row in self.rows]
        self.table.value = {"data": data, "index": list(range(1, len(data) + 1)),
                            "columns": columns}
        self.table.native.resizeColumnsToContents()
        self.export_button.enabled = bool(self.rows)

    def export_csv(self, path) -> Path:
        """Write the rows to `path` as CSV (full precision, NaN as empty); return the path."""
        path = Path(path)
        with path.open("w", newline="", encoding="utf-8") as handle:
            writer = csv.DictWriter(handle, fieldnames=self.columns)
            writer.writeheader()
            for row in self.rows:
                writer.writerow({key: "" if isinstance(value, float) and math.isnan(value)
                                 else value for key, value in row.items()})
        return path

    def _ask_and_export(self, *_):
        from qtpy.QtWidgets import QFileDialog

        path, _filter = QFileDialog.getSaveFileName(
            self.native, "Export results as CSV", f"{self.name}.csv", "CSV files (*.csv)"
        )
        if not path:
            return
        try:
            self.export_csv(path)
        except OSError as exc:
            from napari.utils.notifications import show_error

            show_error(f"napari-moire: could not write {path}: {exc}")
            return
        from napari.utils.notifications import show_info

        show_info(f"napari-moire: results written to {path}")
