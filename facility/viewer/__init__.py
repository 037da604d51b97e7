"""The live rerun viewer of a run: 3D scene(s), plots, default layout (docs/viewer.png).

``RunViewer`` is driven by ``facility.run.run_scenario`` (``viewer_mode=``) through the
loop's block hook; ``facility run SCENARIO --viewer save|spawn|web|none`` picks the mode.
The rerun work runs in a worker process (``facility.viewer.worker``).
"""

from facility.viewer.display_model import servicer_display_model
from facility.viewer.run_viewer import RunViewer, ViewerStats
from facility.viewer.scene import SceneMirror, body_entity_paths, joint_columns
from facility.viewer.series import Series, euler321_from_quat_wxyz, series_for
from facility.viewer.sinks import RRD_NAME, VIEWER_MODES

__all__ = [
    "RunViewer",
    "ViewerStats",
    "servicer_display_model",
    "SceneMirror",
    "body_entity_paths",
    "joint_columns",
    "Series",
    "series_for",
    "euler321_from_quat_wxyz",
    "RRD_NAME",
    "VIEWER_MODES",
]
