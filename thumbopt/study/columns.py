"""Columns of a results table as numpy arrays, read from the Arrow buffers.

pyarrow's own ``to_numpy`` imports pandas on its first call (0.2-0.5 s on the development
machine, measured in a study's summaries), which a study never needs otherwise; numbers and
booleans without nulls are read here from their buffers (a view for a one-chunk column), anything
else falls back to pyarrow.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

_DTYPES = {
    "int8": "i1",
    "int16": "i2",
    "int32": "i4",
    "int64": "i8",
    "uint8": "u1",
    "uint16": "u2",
    "uint32": "u4",
    "uint64": "u8",
    "halffloat": "f2",
    "float": "f4",
    "double": "f8",
}


def array_numbers(arr: pa.Array) -> np.ndarray:
    """(len,) the values of a numeric or boolean Arrow array (a read-only view of its buffer for
    numbers without nulls; pyarrow's conversion for anything else)."""
    if arr.null_count == 0 and len(arr):
        kind = str(arr.type)
        if kind == "bool":
            bits = np.frombuffer(arr.buffers()[1], dtype=np.uint8)
            return np.unpackbits(bits, count=arr.offset + len(arr), bitorder="little")[arr.offset :].astype(bool)
        dtype = _DTYPES.get(kind)
        if dtype is not None:
            dt = np.dtype(dtype)
            return np.frombuffer(arr.buffers()[1], dtype=dt, count=len(arr), offset=arr.offset * dt.itemsize)
    return arr.to_numpy(zero_copy_only=False)


def numbers(table: pa.Table, name: str) -> np.ndarray:
    """(rows,) column ``name`` of ``table`` as numpy (:func:`array_numbers` of each chunk)."""
    col = table.column(name)
    chunks = col.chunks if isinstance(col, pa.ChunkedArray) else [col]
    if len(chunks) == 1:
        return array_numbers(chunks[0])
    if not chunks:
        return col.to_numpy(zero_copy_only=False)
    return np.concatenate([array_numbers(c) for c in chunks])
