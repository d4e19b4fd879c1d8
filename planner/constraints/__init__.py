"""Path constraints: obstacle keep-out zones, workspace bounds, state triggers.

Every constraint family is a *row provider*: around a reference path it returns linear
rows over the two end poses of every interval, ``g . [x_a, y_a, th_a, x_b, y_b, th_b]
>= e`` (the convexification the subproblem uses), and, for any path, the true nonlinear
violation per interval (m) that the merit sees.
"""

from planner.constraints.bounds import WorkspaceBounds
from planner.constraints.keepout import KeepOutZones, body_points
from planner.constraints.rows import RowProvider, Rows, stack_rows
from planner.constraints.triggers import PaperReverseTrigger, stc

__all__ = [
    "KeepOutZones", "PaperReverseTrigger", "RowProvider", "Rows", "WorkspaceBounds",
    "body_points", "stack_rows", "stc",
]
