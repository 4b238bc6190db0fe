"""Reading a recording back with the SDK's reader: its entities, counts and blueprint views; the viewer command."""

from __future__ import annotations

import re
import shutil
import sys
from pathlib import Path
from typing import Any

import numpy as np
from rerun.chunk import RrdReader

_LINES_RE = re.compile(r"^/world/.*/lines$")
_PLAN_RE = re.compile(r"/plan$")
_FINGERS_RE = re.compile(r"^/hand/.*/fingers$")
_ENDS_RE = re.compile(r"/ends$")
_PATH_POINTS_RE = re.compile(r"^/world/.*/(plan|rollout\d+)$")


class RecordingError(RuntimeError):
    """A recording could not be read back (missing, truncated, or not an RRD file)."""


def recording_summary(path: str | Path) -> dict[str, Any]:
    """Read a recording back with the SDK's reader.

    Returns ``{"entity_paths": sorted entity paths as Rerun writes them ("/world/g0/..."), "rollouts": the number of
    rollouts drawn (lines on the ``.../lines`` entities), "plans": the number of distinct ``.../plan`` entities,
    "step_points": the number of 2-D positions of plans and rollouts logged on the ``step`` timeline, "ends": the
    number of end markers, "hands": the number of 3-D hands, "hand_steps": the poses logged for them (finger sets on
    the ``step`` timeline), "blueprints": the number of blueprint stores in the file}``. Raises
    :class:`RecordingError` naming the file when it cannot be read (missing, truncated, no footer, no recording in
    it).
    """
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"no Rerun recording at {path}")
    try:
        reader = RrdReader(path)
        blueprints = len(reader.blueprints())
        entities = reader.store().schema().entity_paths()
        strips = _instances(reader, is_static=True, component="LineStrips2D:strips", entity=_LINES_RE)
        points = _instances(reader, is_static=False, component="Points2D:positions", entity=_PATH_POINTS_RE)
        ends = _instances(reader, is_static=False, component="Points2D:positions", entity=_ENDS_RE)
        fingers = _instances(reader, is_static=False, component="Capsules3D:translations", entity=_FINGERS_RE)
    except Exception as e:  # the reader raises RuntimeError / ValueError with its own wording
        raise RecordingError(f"could not read Rerun recording {path}: {e}") from e
    entities = sorted(set(entities))
    return {
        "entity_paths": entities,
        "rollouts": strips,
        "plans": sum(1 for e in entities if _PLAN_RE.search(e)),
        "step_points": points,
        "ends": ends,
        "hands": sum(1 for e in entities if _FINGERS_RE.search(e)),
        "hand_steps": fingers // 4,
        "blueprints": blueprints,
    }


def blueprint_views(path: str | Path) -> list[dict[str, Any]]:
    """The views of the recording's (first) blueprint, each as ``{"entity": its blueprint entity, "class": "2D",
    "3D", "TimeSeries" or "TextDocument", "name", "origin", "contents": its contents query (a list of entity path
    expressions), "hidden": the entity paths it hides (``EntityBehavior(visible=False)`` overrides, sorted),
    "bounds": a 2-D view's visual bounds ``{"x_range", "y_range"}`` (the view's own coordinates) or None, "eye": a
    3-D view's eye ``{"position", "look_target", "eye_up"}`` or None, "legend": a time series' legend ``{"visible",
    "corner"}`` as set (None where not)}``; :class:`RecordingError` naming the file when it holds no blueprint."""
    path = Path(path)
    try:
        reader = RrdReader(path)
        stores = reader.blueprints()
        if not stores:
            raise ValueError("no blueprint in it")

        def column(component: str) -> dict[str, Any]:
            return {c.entity_path: c.to_record_batch().column(component)[0].as_py()
                    for c in reader.stream(store=stores[0]).filter(is_static=False, components=component)}

        classes = column("ViewBlueprint:class_identifier")
        names = column("ViewBlueprint:display_name")
        origins = column("ViewBlueprint:space_origin")
        queries = {e.removesuffix("/ViewContents"): q for e, q in column("ViewContents:query").items()}
        hidden: dict[str, list[str]] = {}
        for e, visible in column("EntityBehavior:visible").items():
            view, _, entity = e.partition("/ViewContents/overrides/")
            if visible == [False]:
                hidden.setdefault(view, []).append("/" + entity.removesuffix("/visualizers"))
        parts = {f"{kind}:{field}": column(f"{kind}:{field}") for kind, fields in _PROPERTIES.items()
                 for field in fields}
    except Exception as e:  # the reader raises RuntimeError / ValueError with its own wording
        raise RecordingError(f"could not read the blueprint of Rerun recording {path}: {e}") from e

    def prop(view: str, kind: str) -> dict[str, Any] | None:
        values = {f: parts[f"{kind}:{f}"].get(f"{view}/{kind}") for f in _PROPERTIES[kind]}
        values = {f: v[0] if isinstance(v, list) and len(v) == 1 else v for f, v in values.items()}
        return values if any(v is not None for v in values.values()) else None

    return [{"entity": view, "class": cls[0], "name": (names.get(view) or [None])[0],
             "origin": (origins.get(view) or [None])[0], "contents": list(queries.get(view) or []),
             "hidden": sorted(hidden.get(view, [])), "bounds": (prop(view, "VisualBounds2D") or {}).get("range"),
             "eye": prop(view, "EyeControls3D"), "legend": prop(view, "PlotLegend")}
            for view, cls in sorted(classes.items())]


_PROPERTIES = {"VisualBounds2D": ("range",), "EyeControls3D": ("position", "look_target", "eye_up"),
               "PlotLegend": ("visible", "corner")}
"""The view properties :func:`blueprint_views` reads back, by archetype and field."""


def _instances(reader: RrdReader, is_static: bool, component: str, entity: re.Pattern[str] | None = None) -> int:
    """How many instances of ``component`` the recording's static or temporal chunks hold (on entities matching
    ``entity``); a static chunk holds its entity's one value."""
    total = 0
    for chunk in reader.stream().filter(is_static=is_static, components=component):
        if entity is None or entity.search(chunk.entity_path):
            column = chunk.to_record_batch().column(component)
            total += int(np.asarray(column.value_lengths().fill_null(0)).sum())
    return total


def rerun_executable() -> str:
    """The ``rerun`` CLI of this environment (the same release as the SDK), else ``rerun`` on ``PATH``."""
    beside = Path(sys.executable).parent / "rerun"
    if beside.is_file():
        return str(beside)
    return shutil.which("rerun") or "rerun"


def replay_command(path: str | Path) -> list[str]:
    """The command that opens the recording in the Rerun viewer."""
    return [rerun_executable(), str(path)]
