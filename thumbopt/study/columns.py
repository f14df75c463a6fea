"""Columns of a results table as numpy arrays, read from the Arrow buffers.

pyarrow's own ``to_numpy`` imports pandas on its first call (0.2-0.5 s on the development
machine, measured in a study's summaries), which a study never needs otherwise; numbers and
booleans without nulls are read here from their buffers (a view for a one-chunk column), anything
else falls back to pyarrow. Text columns (plain or dictionary-encoded, as a report reads them) are
given as integer codes into their distinct words (:func:`text_codes`).
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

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


def is_text(arr: pa.Array | pa.ChunkedArray | pa.Field) -> bool:
    """Is the column text: strings, or a dictionary of strings (``read_dictionary``)?"""
    t = arr.type
    if pa.types.is_dictionary(t):
        t = t.value_type
    return pa.types.is_string(t) or pa.types.is_large_string(t)


def text_codes(col: pa.Array | pa.ChunkedArray) -> tuple[np.ndarray, list[str]]:
    """``(codes, words)`` of a text column (:func:`is_text`): ``(rows,)`` int64, per row the index of
    its word in ``words``, the distinct words in the order of their first row. A plain column is
    dictionary-encoded by pyarrow (the strings never become Python or numpy strings row by row); a
    dictionary column keeps its codes, renumbered in that order (its dictionary may hold words in
    another order, or words no row has)."""
    arr = col.combine_chunks() if isinstance(col, pa.ChunkedArray) else col
    if not pa.types.is_dictionary(arr.type):
        enc = arr.dictionary_encode()
        return array_numbers(enc.indices).astype(np.int64), [str(w) for w in enc.dictionary.to_pylist()]
    index = array_numbers(arr.indices).astype(np.int64)
    used = array_numbers(pc.unique(arr.indices)).astype(np.int64)  # (in the order of first appearance)
    rank = np.zeros(len(arr.dictionary), dtype=np.int64)
    rank[used] = np.arange(used.size)
    words = arr.dictionary.to_pylist()
    return rank[index], [str(words[i]) for i in used]


def numbers(table: pa.Table, name: str) -> np.ndarray:
    """(rows,) column ``name`` of ``table`` as numpy (:func:`array_numbers` of each chunk)."""
    col = table.column(name)
    chunks = col.chunks if isinstance(col, pa.ChunkedArray) else [col]
    if len(chunks) == 1:
        return array_numbers(chunks[0])
    if not chunks:
        return col.to_numpy(zero_copy_only=False)
    return np.concatenate([array_numbers(c) for c in chunks])
