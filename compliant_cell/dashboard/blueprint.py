"""The layout a new user sees: the scene on the left, the episode's signals on the right, the
events below."""

from __future__ import annotations

import rerun.blueprint as rrb

from ..sim_cell.initial import MOUTH

__all__ = ["blueprint"]

#: The 3-D view's camera (world frame, m): in front of the two arms (which face +x) and above
#: them, looking at the hole's mouth, so both arms, the peg and the hole block are in view.
LOOK_AT = tuple(float(v) for v in MOUTH)
EYE = (LOOK_AT[0] + 1.3, LOOK_AT[1] - 0.25, LOOK_AT[2] + 0.55)


def blueprint() -> rrb.Blueprint:
    plots = rrb.Vertical(
        rrb.TimeSeriesView(name="insertion (truth)", origin="/plots/truth"),
        rrb.Tabs(
            rrb.TimeSeriesView(name="master wrench", origin="/plots/master/wrench"),
            rrb.TimeSeriesView(name="slave wrench", origin="/plots/slave/wrench"),
        ),
        rrb.Tabs(
            rrb.TimeSeriesView(name="master pose error", origin="/plots/master/pose_error"),
            rrb.TimeSeriesView(name="slave pose error", origin="/plots/slave/pose_error"),
        ),
        rrb.Tabs(
            rrb.TimeSeriesView(name="master joints", origin="/plots/master/q"),
            rrb.TimeSeriesView(name="slave joints", origin="/plots/slave/q"),
            rrb.TimeSeriesView(name="master torques", origin="/plots/master/tau"),
            rrb.TimeSeriesView(name="slave torques", origin="/plots/slave/tau"),
        ),
    )
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(rrb.Spatial3DView(name="cell", origin="/world",
                                             eye_controls=rrb.EyeControls3D(
                                                 position=EYE, look_target=LOOK_AT,
                                                 eye_up=(0.0, 0.0, 1.0))), plots,
                           column_shares=[3, 2]),
            rrb.Horizontal(rrb.TextLogView(name="events", origin="/events"),
                           rrb.TextLogView(name="parameters", origin="/params")),
            row_shares=[4, 1],
        ),
        rrb.TimePanel(state="collapsed"),
        collapse_panels=False,
    )
