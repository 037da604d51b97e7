"""The default layout: 3D views on the left, the plots on the right, two per row."""

from __future__ import annotations

import rerun.blueprint as rrb

from facility.viewer.scene import CameraHint
from facility.viewer.series import Series

__all__ = ["default_blueprint", "EVENTS_ENTITY", "CONTACT_EVENTS_ENTITY", "CONTACT_PLOTS"]

EVENTS_ENTITY = "events"
CONTACT_EVENTS_ENTITY = "events/contact"  # contact begins/ends, gripper closes: info lines

_FULL_WIDTH = ("plots/joints/", "plots/contact/")  # seven lines, or a state strip: a row of their own
# Plots of contact and capture (series.contact_series_for): a tab of their own beside the motion's.
CONTACT_PLOTS = ("plots/ft/", "plots/contact/", "plots/client/")


def _view3d(origin: str, title: str, camera: CameraHint) -> rrb.Spatial3DView:
    return rrb.Spatial3DView(
        origin=origin, name=title, background=[32, 34, 40],
        eye_controls=rrb.EyeControls3D(position=camera.position, look_target=camera.look_target,
                                       eye_up=(0.0, 0.0, 1.0)),
    )


def _plot_rows(series: list[Series]) -> list:
    rows, pair = [], []
    for s in series:
        view = rrb.TimeSeriesView(origin=s.entity, name=s.title)
        if s.entity.startswith(_FULL_WIDTH):
            rows += [rrb.Horizontal(*pair)] if pair else []
            rows.append(view)
            pair = []
            continue
        pair.append(view)
        if len(pair) == 2:
            rows.append(rrb.Horizontal(*pair))
            pair = []
    return rows + ([rrb.Horizontal(*pair)] if pair else [])


def default_blueprint(scenes: list[tuple[str, str, CameraHint]], series: list[Series]) -> rrb.Blueprint:
    """``scenes``: (entity root, title, camera) per 3D view, top to bottom."""
    views3d = [_view3d(root, title, cam) for root, title, cam in scenes]
    # A safety stop (rule, channel, value, limit) shows as a log line at its time.
    has_contact = any(s.entity.startswith(CONTACT_PLOTS) for s in series)
    events = rrb.TextLogView(origin=EVENTS_ENTITY,
                             name="Events (safety stop, contact, capture)" if has_contact else "Safety events")
    shares = [5, 1] if len(views3d) == 1 else [3] + [2] * (len(views3d) - 1) + [1]
    left = rrb.Vertical(*views3d, events, row_shares=shares)
    motion = [s for s in series if not s.entity.startswith(CONTACT_PLOTS)]
    ft = [s for s in series if s.entity.startswith(CONTACT_PLOTS[0])]
    contact = [s for s in series if s.entity.startswith(CONTACT_PLOTS[1:])]
    plots = rrb.Vertical(*_plot_rows(motion), name="Motion")
    if ft or contact:  # the contact tabs first: the reason for such a run
        tabs = [rrb.Vertical(*_plot_rows(group), name=name)
                for group, name in ((contact, "Contact, client"), (ft, "F/T sensors")) if group]
        plots = rrb.Tabs(*tabs, plots)
    return rrb.Blueprint(
        rrb.Horizontal(left, plots, column_shares=[2, 3]),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed"),
    )
