"""Path constraints at nodes: obstacle keep-out zones, workspace bounds, state triggers.

Every constraint family is a *row provider*: around a reference path it returns linear
rows ``g . [x, y, heading] >= e`` per node (the convexification the subproblem uses)
and, for any path, the true nonlinear violation per node (m) that the merit sees.
"""

from planner.constraints.bounds import WorkspaceBounds
from planner.constraints.keepout import KeepOutZones, body_points
from planner.constraints.rows import RowProvider, Rows, stack_rows
from planner.constraints.triggers import PaperReverseTrigger, stc

__all__ = [
    "KeepOutZones", "PaperReverseTrigger", "RowProvider", "Rows", "WorkspaceBounds",
    "body_points", "stack_rows", "stc",
]
