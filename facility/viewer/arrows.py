"""Force arrows: the tool's contact wrench and the wrist F/T reading, drawn in the 3D views.

Frames (docs/contact.md, facility/tool/ft_sensor.py): ``contact_f*`` (the truth: the
force the client's plate, or the ``ee_wrench`` fault, exerts on the tool) and
``ft_comp_f*`` (the wrist sensor's reading with the tool's gravity and inertia removed:
the facility's estimate of the same force) are in the tool frame's axes. The tool frame
is the flange's (``lwr/tool`` site; the tool body and the F/T site sit on it), which is
also the flight software's end-effector frame: in an inertial view its pose is the
trace's ``ee_pos_*`` / ``ee_quat_*``; in the lab it is the lab mirror's ``lwr/tool``
site. The arrow starts at the probe's centre (``arm.tool.probe_tip_m``, tool frame),
where the contact is, or at the flange without a probe, and points along the force on
the tool; its length is ``ARROW_M_PER_N`` per newton.

The client flange's reading (``ft_client_*``) carries the mockup's weight (~1 kN) next
to contact forces of a few newtons: it is plotted (series.py), not drawn.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from facility.models import LWR_PREFIX, TOOL_SITE

__all__ = ["ForceArrows", "ArrowSpec", "ARROW_M_PER_N", "TOOL_SITE_NAME", "arrow_specs"]

# 80 mm per newton: the contact scenarios' ~5 N preload is a 0.4 m arrow, clear of the
# tool and the plate and visible in a view of the whole lab; a display choice, not physics.
ARROW_M_PER_N = 0.08
TOOL_SITE_NAME = LWR_PREFIX + TOOL_SITE

# channel stem -> (entity leaf, colour RGBA, label)
_CHANNELS = {
    "contact": ("contact_force", (230, 60, 50, 255), "contact force (truth)"),
    "ft_comp": ("ft_comp_force", (60, 200, 90, 255), "wrist F/T, compensated"),
}


@dataclass(frozen=True)
class ArrowSpec:
    """One arrow entity: which force columns, drawn how."""

    stem: str
    entity_leaf: str
    color: tuple[int, int, int, int]
    label: str


def arrow_specs(columns: list[str]) -> list[ArrowSpec]:
    """The arrows a trace with these columns supports (none without a tool)."""
    return [ArrowSpec(stem, *_CHANNELS[stem]) for stem in _CHANNELS if f"{stem}_fx" in columns]


def _rot_wxyz(quat_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrices (n, 3, 3) of unit quaternions (n, 4) wxyz, vectorised."""
    q = quat_wxyz / np.linalg.norm(quat_wxyz, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1),
    ], axis=1)


class ForceArrows:
    """Origins and vectors of the force arrows of one 3D view, for blocks of trace rows.

    Args:
        root: the view's entity root ("inertial", "lab"); arrows go to ``root/forces/<leaf>``.
        columns: the trace columns.
        probe_tip_m: the probe's centre in the tool frame [m] (zeros: the flange).
        frame: "trace" (the tool pose from ee_pos/ee_quat: inertial views) or "site" (the
            mirror's ``lwr/tool`` site pose, given to ``compute``: the lab).
    """

    def __init__(self, root: str, columns: list[str], probe_tip_m=(0.0, 0.0, 0.0), frame: str = "trace") -> None:
        ix = {c: i for i, c in enumerate(columns)}
        self.root = root
        self.frame = frame
        self.specs = arrow_specs(columns)
        self.probe_tip_m = np.asarray(probe_tip_m, float)
        self._force = [np.array([ix[f"{s.stem}_f{a}"] for a in "xyz"]) for s in self.specs]
        self._ee_pos = np.array([ix[f"ee_pos_{a}"] for a in "xyz"])
        self._ee_quat = np.array([ix[f"ee_quat_{a}"] for a in "wxyz"])

    def entity(self, spec: ArrowSpec) -> str:
        return f"{self.root}/forces/{spec.entity_leaf}"

    def compute(self, rows: np.ndarray, site_pos_m: np.ndarray | None = None, site_rot: np.ndarray | None = None
                ) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """(entity, origins (n, 3) [m], vectors (n, 3) [m]) per arrow, for ``rows``.

        ``site_pos_m`` (n, 3) and ``site_rot`` (n, 3, 3): the tool frame's pose in the
        view's frame per row ("site" views).
        """
        if not self.specs:
            return []
        if self.frame == "trace":
            pos, rot = rows[:, self._ee_pos], _rot_wxyz(rows[:, self._ee_quat])
        else:
            pos, rot = site_pos_m, site_rot
        origin = pos + rot @ self.probe_tip_m
        return [(self.entity(s), origin, np.einsum("nij,nj->ni", rot, rows[:, idx]) * ARROW_M_PER_N)
                for s, idx in zip(self.specs, self._force)]
