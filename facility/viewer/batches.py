"""Many entities in one rerun call: an Arrow record batch for ``RecordingStream.send_dataframe``.

Measured here (rerun 0.41, 2-core VM): ``send_columns`` of a Transform3D column costs
~160-250 us per entity, ``log`` ~130 us per entity and sample; one ``send_dataframe``
costs ~150 us plus ~45 us per entity, whatever the number of rows. So the viewer puts
several entities and many samples into each call. Columns follow rerun's documented
``rerun:*`` field metadata (see ``rerun.chunk.Chunk.from_record_batch``); the read-back
test (tests/test_viewer.py) checks that rerun stores them as Transform3D / Scalars.
"""

from __future__ import annotations

import functools

import numpy as np
import pyarrow as pa

__all__ = ["BatchBuilder", "TIMELINE"]

TIMELINE = "sim_time"
_VEC3 = pa.list_(pa.field("item", pa.float32(), nullable=False), 3)
_VEC4 = pa.list_(pa.field("item", pa.float32(), nullable=False), 4)
_SCALARS = pa.list_(pa.float64())
_INDEX = pa.field(TIMELINE, pa.duration("ns"), metadata={b"rerun:kind": b"index", b"rerun:index_name": TIMELINE.encode()})
_COMPONENTS = {  # kind -> (component, component type, archetype, arrow type)
    "translation": ("Transform3D:translation", "rerun.components.Translation3D", "rerun.archetypes.Transform3D", _VEC3),
    "quaternion": ("Transform3D:quaternion", "rerun.components.RotationQuat", "rerun.archetypes.Transform3D", _VEC4),
    "scalars": ("Scalars:scalars", "rerun.components.Scalar", "rerun.archetypes.Scalars", _SCALARS),
    "arrow_vectors": ("Arrows3D:vectors", "rerun.components.Vector3D", "rerun.archetypes.Arrows3D", _VEC3),
    "arrow_origins": ("Arrows3D:origins", "rerun.components.Position3D", "rerun.archetypes.Arrows3D", _VEC3),
}


@functools.lru_cache(maxsize=4096)
def _field(entity: str, kind: str) -> pa.Field:
    name, ctype, archetype, dtype = _COMPONENTS[kind]
    path = "/" + entity.lstrip("/")
    return pa.field(f"{path}:{name}", dtype, metadata={
        b"rerun:kind": b"data", b"rerun:entity_path": path.encode(), b"rerun:component": name.encode(),
        b"rerun:component_type": ctype.encode(), b"rerun:archetype": archetype.encode()})


class BatchBuilder:
    """Columns sharing one ``sim_time`` index; ``build()`` gives the record batch.

    Args:
        t_s: sample times [s] (the trace's ``t_s``), one per row of every column.
    """

    def __init__(self, t_s: np.ndarray) -> None:
        self.n = len(t_s)
        self._fields_out = [_INDEX]
        self._arrays = [pa.array(np.rint(np.asarray(t_s) * 1e9).astype(np.int64), type=pa.duration("ns"))]

    def _add(self, entity: str, kind: str, array: pa.Array) -> None:
        self._fields_out.append(_field(entity, kind))
        self._arrays.append(array)

    def add_transforms(self, entity: str, pos_m: np.ndarray, quat_xyzw: np.ndarray) -> None:
        """One Transform3D per row: ``pos_m`` (n, 3), ``quat_xyzw`` (n, 4), float32."""
        # A plain (not list) column holds one instance per row; rerun wraps it.
        self._add(entity, "translation", pa.FixedSizeListArray.from_arrays(np.ravel(pos_m), type=_VEC3))
        self._add(entity, "quaternion", pa.FixedSizeListArray.from_arrays(np.ravel(quat_xyzw), type=_VEC4))

    def add_arrows(self, entity: str, origins_m: np.ndarray, vectors_m: np.ndarray) -> None:
        """One Arrows3D instance per row: ``origins_m``, ``vectors_m`` (n, 3) [m], float32."""
        for kind, v in (("arrow_origins", origins_m), ("arrow_vectors", vectors_m)):
            flat = np.ravel(np.asarray(v, dtype=np.float32))
            self._add(entity, kind, pa.FixedSizeListArray.from_arrays(flat, type=_VEC3))

    def add_scalars(self, entity: str, values: np.ndarray) -> None:
        """``values`` (n, k): k scalars per row (one plotted line each)."""
        n, k = values.shape
        offsets = pa.array(np.arange(0, n * k + 1, k, dtype=np.int32))
        self._add(entity, "scalars", pa.ListArray.from_arrays(offsets, pa.array(np.ravel(values), type=pa.float64())))

    def build(self) -> pa.RecordBatch:
        return pa.RecordBatch.from_arrays(self._arrays, schema=pa.schema(self._fields_out))
