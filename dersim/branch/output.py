"""Writing branches as they are computed: a CSV flushed per point and a JSON of the events.

The CSV has one row per point (``BranchPoint.row``): the branch's id, the point's index and label
(``EP`` at the ends, ``LP`` at a fold, ``BP`` at a branch point, as AUTO labels them), the
parameter, ``Mbar``, ``D``, the tip, the stability and the step. Every row is flushed as soon as
its point is found, so a run that is killed keeps every point it finished. The events go to
``FILE.events.json``, rewritten whole (to a temporary file renamed over it) after each event.
A two-parameter locus goes to ``FILE.locus.csv`` (``LocusWriter``), a row per point, flushed too.
The VTK series of a branch's states is ``export.write_branch_series``'s.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

from dersim.results import jsonable

__all__ = ["BranchWriter", "LocusWriter", "point_columns"]


def point_columns(param: str) -> list[str]:
    return ["branch", "index", "label", param, "Mbar", "D", "tip_x", "tip_y", "tip_z", "stable", "unstable_modes",
            "neutral_modes", "lowest_eigenvalue", "stability_kind", "tangent_p", "ds", "newton", "residual"]


class BranchWriter:
    """``on_point`` and ``on_event`` callbacks that write ``path`` (CSV) and its events JSON."""

    def __init__(self, path, param: str, header: dict | None = None):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.param = param
        self.events_path = self.path.with_suffix(".events.json")
        self._file = open(self.path, "w", newline="")
        self._csv = csv.DictWriter(self._file, fieldnames=point_columns(param))
        self._csv.writeheader()
        self._file.flush()
        self.events = []
        self.header = header or {}
        self._write_events()

    def on_point(self, point) -> None:
        self._csv.writerow({k: (f"{v:.12g}" if isinstance(v, float) else v) for k, v in point.row(self.param).items()})
        self._file.flush()

    def on_event(self, event) -> None:
        self.events.append(event.to_dict())
        self._write_events()

    def _write_events(self) -> None:
        tmp = self.events_path.with_suffix(".json.tmp")
        with open(tmp, "w") as f:
            json.dump(jsonable({**self.header, "param": self.param, "events": self.events}), f)
        os.replace(tmp, self.events_path)

    def close(self) -> None:
        self._file.close()


class LocusWriter:
    """An ``on_point`` callback for ``locus`` that writes its points to ``path`` (CSV), flushed per point."""

    def __init__(self, path, params):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.params = tuple(params)
        self._file = open(self.path, "w", newline="")
        self._csv = csv.DictWriter(self._file, fieldnames=["index", *self.params, "Mbar", "tip_x", "tip_y", "tip_z",
                                                           "mu", "newton"])
        self._csv.writeheader()

    def on_point(self, point) -> None:
        self._csv.writerow(point.row(self.params))
        self._file.flush()

    def close(self) -> None:
        self._file.close()


