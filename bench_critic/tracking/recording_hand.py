"""The recording's hand in 3-D and its time series: a rollout's hand posed at each step from its recorded pose.

See :mod:`bench_critic.tracking.recording` for the entity layout.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
import rerun as rr

from bench_critic.tracking.recording_layout import finger_capsules, hand_entity, series_root
from bench_critic.tracking.recording_style import (
    FINGER_COLOR,
    OBJECT_COLOR,
    PALM_COLOR,
    TIMELINE,
    Color,
    _shade,
)


def _series(rec: rr.RecordingStream, entity: str, steps: np.ndarray, values: np.ndarray, names: Sequence[str],
            colors: Sequence[Color], timeline: str = TIMELINE) -> None:
    """Time series at ``entity``: ``values`` (n, m) at ``steps``, m named lines; steps where any is NaN are left out."""
    values = np.asarray(values, dtype=np.float64).reshape(len(steps), -1)
    ok = np.isfinite(values).all(axis=1)
    if not ok.any():
        return
    rec.log(entity, rr.SeriesLines(names=list(names), colors=[c[:3] for c in colors]), static=True, strict=True)
    m = values.shape[1]
    rec.send_columns(entity, indexes=[rr.TimeColumn(timeline, sequence=np.asarray(steps, np.int64)[ok])],
                     columns=rr.Scalars.columns(scalars=values[ok].reshape(-1)).partition(np.full(int(ok.sum()), m)),
                     strict=True)


def _column(rows: pd.DataFrame, name: str) -> np.ndarray:
    """A float column of ``rows``, NaN where the table predates it."""
    return rows[name].to_numpy(dtype=np.float64) if name in rows else np.full(len(rows), np.nan)


def _log_hand(rec: rr.RecordingStream, plan: Any, k: int, poses: pd.DataFrame, outcome: str,
              offset_mm: tuple[float, float], load_rows: pd.DataFrame, color: Color) -> None:
    """One rollout's hand, posed at each step from its recorded joint angles and object pose, and its loads."""
    goal, variant, seed = int(plan.goal), str(plan.variant), int(plan.plan_seed)
    poses = poses.sort_values("step", kind="stable")
    g = poses.iloc[0]
    steps = poses["step"].to_numpy(np.int64)
    root = hand_entity(goal, variant, seed, k)
    rec.log(root, rr.Transform3D(translation=[offset_mm[0], offset_mm[1], 0.0]), static=True, strict=True)
    px, r_link = float(g.pivot_x_mm), float(g.link_radius_mm)
    rec.log(f"{root}/label", rr.Points3D([[0.0, -185.0, 0.0]], radii=0.1, labels=f"{variant}\ns{seed} r{k}: {outcome}",
                                         show_labels=True, colors=color[:3]), static=True, strict=True)
    depth = float(g.object_length_mm)
    # The palm between the pivots (and, on a rigid palm, down to its face).
    rec.log(f"{root}/palm/base", rr.Boxes3D(centers=[[0.0, 8.0, 0.0]], half_sizes=[[px + r_link, 8.0, depth / 2]],
                                            colors=PALM_COLOR, fill_mode="solid"), static=True, strict=True)
    if float(g.palm_pad) > 0.5:
        pad = float(g.pad_face_mm) + float(g.pad_radius_mm) + poses["pad_mm"].to_numpy(np.float64)
        rec.log(f"{root}/palm/pad", rr.Cylinders3D.from_fields(lengths=[depth], radii=[float(g.pad_radius_mm)],
                                                               colors=[PALM_COLOR], fill_mode="solid"),
                static=True, strict=True)
        rec.send_columns(f"{root}/palm/pad", indexes=[rr.TimeColumn(TIMELINE, sequence=steps)],
                         columns=rr.Cylinders3D.columns(centers=np.stack([np.zeros_like(pad), pad, np.zeros_like(pad)],
                                                                         axis=1)), strict=True)
    else:
        face, half_w = float(g.palm_face_mm), float(g.palm_half_width_mm)
        rec.log(f"{root}/palm/face", rr.Boxes3D(centers=[[0.0, face / 2, 0.0]], half_sizes=[[half_w, -face / 2, 20.0]],
                                                colors=PALM_COLOR, fill_mode="solid"), static=True, strict=True)
    q = poses[["q_left_proximal", "q_left_distal", "q_right_proximal", "q_right_distal"]].to_numpy(np.float64)
    starts, quats, lengths = finger_capsules(q, px, float(g.proximal_length_mm), float(g.distal_length_mm))
    rec.log(f"{root}/fingers", rr.Capsules3D.from_fields(lengths=lengths[0], radii=np.full(4, r_link),
                                                         colors=[FINGER_COLOR] * 4, fill_mode="solid"),
            static=True, strict=True)
    n = len(steps)
    rec.send_columns(f"{root}/fingers", indexes=[rr.TimeColumn(TIMELINE, sequence=steps)],
                     columns=rr.Capsules3D.columns(translations=starts.reshape(-1, 3),
                                                   quaternions=quats.reshape(-1, 4)).partition(np.full(n, 4)),
                     strict=True)
    obj = poses[["object_x_mm", "object_y_mm"]].to_numpy(np.float64)
    centers = np.concatenate([obj, np.zeros((n, 1))], axis=1)
    radius = float(g.object_radius_mm)
    rec.log(f"{root}/object", rr.Cylinders3D.from_fields(lengths=[depth], radii=[radius], colors=[OBJECT_COLOR],
                                                         fill_mode="solid"), static=True, strict=True)
    rec.send_columns(f"{root}/object", indexes=[rr.TimeColumn(TIMELINE, sequence=steps)],
                     columns=rr.Cylinders3D.columns(centers=centers), strict=True)
    angle = poses["object_angle_rad"].to_numpy(np.float64)
    rim = centers + np.stack([radius * np.cos(angle), radius * np.sin(angle), np.full(n, depth / 2 + 0.5)], axis=1)
    face = centers + np.array([0.0, 0.0, depth / 2 + 0.5])
    rec.log(f"{root}/object/mark", rr.LineStrips3D.from_fields(radii=[1.0], colors=[(60, 40, 20)]), static=True,
            strict=True)
    rec.send_columns(f"{root}/object/mark", indexes=[rr.TimeColumn(TIMELINE, sequence=steps)],
                     columns=rr.LineStrips3D.columns(strips=list(np.stack([face, rim], axis=1))), strict=True)
    if len(load_rows):
        load_rows = load_rows.sort_values("step", kind="stable")
        loads = np.stack([_column(load_rows, "load_left_n"), _column(load_rows, "load_right_n")], axis=1)
        name = f"{variant} s{seed} rollout {k}"
        _series(rec, f"{series_root('loads', goal, variant, seed)}/rollout{k}", load_rows["step"].to_numpy(np.int64),
                loads, [f"{name} left", f"{name} right"], [_shade(color, 0.6), _shade(color, 0.85)])
