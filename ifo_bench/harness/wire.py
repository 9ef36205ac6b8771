"""The messages between the harness and the agent process, encoded without pickle.

The harness must never unpickle what the agent process sends (unpickling runs code), so
messages are plain data: ``None``, ``bool``, ``int``, ``float``, ``str``, ``bytes``, lists,
tuples, string-keyed dicts and numeric numpy arrays. A message is a JSON header, in which
each array or bytes value is a reference, followed by the raw buffers; decoding reads them
back with ``np.frombuffer``: nothing in a message can name a class or a function.
"""

from __future__ import annotations

import json
import struct
from typing import Any

import numpy as np

#: Array dtypes a message may carry (bool, signed and unsigned integers, floats).
ARRAY_KINDS = "biuf"
_LENGTH = struct.Struct("<I")


class WireError(ValueError):
    """A message that is not plain data, or not one this codec wrote."""


def encode(message: Any) -> bytes:
    """``message`` as bytes (see the module's docstring for what it may hold)."""
    buffers: list[bytes] = []

    def plain(value: Any) -> Any:
        if value is None or isinstance(value, (bool, str)):
            return value
        if isinstance(value, (int, float)):
            return value if not isinstance(value, float) or np.isfinite(value) else {"$f": repr(value)}
        if isinstance(value, np.generic):
            return plain(value.item())
        if isinstance(value, (bytes, bytearray, memoryview)):
            buffers.append(bytes(value))
            return {"$b": len(buffers) - 1}
        if isinstance(value, np.ndarray):
            if value.dtype.kind not in ARRAY_KINDS:
                raise WireError(f"an array of dtype {value.dtype} cannot cross the boundary (numbers and bools only)")
            array = np.ascontiguousarray(value)
            buffers.append(array.tobytes())
            return {"$a": len(buffers) - 1, "dtype": array.dtype.str, "shape": list(array.shape)}
        if isinstance(value, (list, tuple)):
            return {"$t": [plain(v) for v in value]} if isinstance(value, tuple) else [plain(v) for v in value]
        if isinstance(value, dict):
            if not all(isinstance(k, str) for k in value):
                raise WireError("only dicts with string keys cross the boundary")
            if any(k.startswith("$") for k in value):
                raise WireError("dict keys starting with '$' are reserved by the wire format")
            return {k: plain(v) for k, v in value.items()}
        raise WireError(f"a {type(value).__name__} cannot cross the boundary (plain data and numeric arrays only)")

    header = json.dumps(plain(message), separators=(",", ":"), allow_nan=False).encode()
    sizes = [len(b) for b in buffers]
    table = json.dumps(sizes).encode()
    return b"".join([_LENGTH.pack(len(header)), header, _LENGTH.pack(len(table)), table, *buffers])


def decode(data: bytes) -> Any:
    """The message that :func:`encode` made of ``data``; :class:`WireError` for anything else."""
    try:
        view = memoryview(data)
        (n,) = _LENGTH.unpack_from(view, 0)
        header = json.loads(bytes(view[4:4 + n]))
        (m,) = _LENGTH.unpack_from(view, 4 + n)
        sizes = json.loads(bytes(view[8 + n:8 + n + m]))
        offset, buffers = 8 + n + m, []
        for size in sizes:
            if not isinstance(size, int) or size < 0 or offset + size > len(view):
                raise WireError("a buffer runs past the message's end")
            buffers.append(view[offset:offset + size])
            offset += size
    except (struct.error, ValueError, TypeError) as exc:
        raise WireError(f"not a message of this codec: {exc}") from None

    def restore(value: Any) -> Any:
        if isinstance(value, list):
            return [restore(v) for v in value]
        if not isinstance(value, dict):
            return value
        if "$a" in value:
            dtype = np.dtype(value["dtype"])
            if dtype.kind not in ARRAY_KINDS:
                raise WireError(f"an array of dtype {dtype} is not allowed")
            return np.frombuffer(buffers[value["$a"]], dtype=dtype).reshape(value["shape"]).copy()
        if "$b" in value:
            return bytes(buffers[value["$b"]])
        if "$t" in value:
            return tuple(restore(v) for v in value["$t"])
        if "$f" in value:
            return float(value["$f"])
        return {k: restore(v) for k, v in value.items()}

    try:
        return restore(header)
    except (IndexError, KeyError, TypeError, ValueError) as exc:
        raise WireError(f"a malformed message: {exc}") from None
