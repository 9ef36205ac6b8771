"""The messages between the harness and the agent process, encoded without pickle.

The harness must never unpickle what the agent process sends (unpickling runs code), so
messages are plain data: ``None``, ``bool``, ``int``, ``float``, ``str``, ``bytes``, lists,
tuples, string-keyed dicts and numeric numpy arrays. A message is a JSON header, in which
each array or bytes value is a reference, followed by the raw buffers; decoding reads them
back with ``np.frombuffer``: nothing in a message can name a class or a function.

The two messages of every env step (an action; the observation, reward, end flags and step
count) and of every evaluation step (an observation; an action) have a fixed binary layout
instead (:func:`encode_step`, :func:`encode_stepped`, :func:`encode_array`; a vector step's
envs in one message, their actions and observations stacked: :func:`encode_steps`,
:func:`encode_steppeds`): they are most of the traffic, and JSON would cost more than the
step itself.
"""

from __future__ import annotations

import json
import math
import struct
from typing import Any

import numpy as np

#: Array dtypes a message may carry (bool, signed and unsigned integers, floats).
ARRAY_KINDS = "biuf"
_LENGTH = struct.Struct("<I")


class WireError(ValueError):
    """A message that is not plain data, or not one this codec wrote."""


#: The first byte of a message: what follows.
GENERAL, STEP, STEPPED, ARRAY, STEPS, STEPPEDS = b"J", b"S", b"s", b"A", b"M", b"m"
_STEP = struct.Struct("<I")  # env index
_STEPPED = struct.Struct("<d??Q")  # reward, terminated, truncated, steps used
_ARRAY_HEAD = struct.Struct("<4sB")  # dtype, ndim


_DTYPES: dict[bytes, np.dtype] = {}  # dtype codes seen, so that the hot path parses each once


def _array_bytes(array: np.ndarray) -> bytes:
    if array.dtype.kind not in ARRAY_KINDS:
        raise WireError(f"an array of dtype {array.dtype} cannot cross the boundary (numbers and bools only)")
    head = _ARRAY_HEAD.pack(array.dtype.str.encode(), array.ndim)
    return head + struct.pack(f"<{array.ndim}I", *array.shape) + array.tobytes()


def _array_from(view: memoryview, offset: int) -> np.ndarray:
    try:
        code, ndim = _ARRAY_HEAD.unpack_from(view, offset)
        dtype = _DTYPES.get(code)
        if dtype is None:
            dtype = np.dtype(code.rstrip(b"\0").decode())
            if dtype.kind not in ARRAY_KINDS:
                raise WireError(f"an array of dtype {dtype} is not allowed")
            _DTYPES[code] = dtype
        offset += _ARRAY_HEAD.size
        shape = struct.unpack_from(f"<{ndim}I", view, offset)
        offset += 4 * ndim
        size = dtype.itemsize * math.prod(shape)
        if offset + size != len(view):
            raise WireError("an array's size does not match its message")
        return np.frombuffer(view[offset:offset + size], dtype=dtype).reshape(shape).copy()
    except (struct.error, TypeError, ValueError, UnicodeDecodeError) as exc:
        raise WireError(f"not an array message: {exc}") from None


def encode_array(array: np.ndarray) -> bytes:
    """One numeric array (an evaluation observation or action)."""
    return ARRAY + _array_bytes(np.asarray(array))


def encode_step(index: int, action: Any) -> bytes:
    """An env step request: the env's index and the action."""
    action = np.asarray(action)
    return STEP + _STEP.pack(index) + _array_bytes(action)


def encode_stepped(obs: np.ndarray, reward: float, terminated: bool, truncated: bool, steps: int) -> bytes:
    """An env step's result, as the agent may see it."""
    return STEPPED + _STEPPED.pack(reward, terminated, truncated, steps) + _array_bytes(np.asarray(obs))


def encode_steps(indices: list[int], actions: list[Any]) -> bytes:
    """One step of several envs: their indices and actions (of one shape and dtype), in
    order: the indices, then the actions as one stacked array."""
    first = np.asarray(actions[0]) if actions else np.zeros(0)
    head = _ARRAY_HEAD.pack(first.dtype.str.encode(), first.ndim + 1) + struct.pack(f"<{first.ndim + 1}I", len(actions),
                                                                                     *first.shape)
    if first.dtype.kind not in ARRAY_KINDS:
        raise WireError(f"an array of dtype {first.dtype} cannot cross the boundary (numbers and bools only)")
    body = b"".join(np.asarray(a, dtype=first.dtype).tobytes() for a in actions)
    return STEPS + struct.pack(f"<I{len(indices)}I", len(indices), *indices) + head + body


def encode_steppeds(results: list[tuple]) -> bytes:
    """The results of :func:`encode_steps`' steps, in order: rewards, end flags and step
    counts, then the observations as one stacked array."""
    n = len(results)
    obs, rewards, terminated, truncated, steps = zip(*results, strict=True) if results else ((), (), (), (), ())
    first = np.asarray(obs[0]) if obs else np.zeros(0)
    head = _ARRAY_HEAD.pack(first.dtype.str.encode(), first.ndim + 1) + struct.pack(f"<{first.ndim + 1}I", n,
                                                                                     *first.shape)
    return (STEPPEDS + struct.pack(f"<I{n}d{2 * n}?{n}Q", n, *rewards, *terminated, *truncated, *steps) + head
            + b"".join(np.asarray(o, dtype=first.dtype).tobytes() for o in obs))


def _vector_head(view: memoryview, fields: str) -> tuple[int, tuple, int]:
    """A vector message's env count, its per-env fields (``fields``: their struct codes,
    one per env each) and where they end."""
    try:
        (count,) = _LENGTH.unpack_from(view, 1)
        layout = struct.Struct("<" + "".join(f"{count}{code}" for code in fields))
        return count, layout.unpack_from(view, 1 + _LENGTH.size), 1 + _LENGTH.size + layout.size
    except struct.error as exc:
        raise WireError(f"a malformed message: {exc}") from None


def _stacked(view: memoryview, offset: int, count: int) -> np.ndarray:
    array = _array_from(view, offset)
    if array.ndim == 0 or array.shape[0] != count:
        raise WireError("a stacked array whose length is not the message's env count")
    return array


def decode_any(data: bytes) -> tuple[bytes, Any]:
    """``(kind, message)`` of any message: :data:`STEP` gives ``(index, action)``,
    :data:`STEPPED` ``(obs, reward, terminated, truncated, steps)``, :data:`ARRAY` the
    array, :data:`GENERAL` what :func:`encode` encoded."""
    view = memoryview(data)
    kind = bytes(view[:1])
    if kind == STEP:
        try:
            (index,) = _STEP.unpack_from(view, 1)
        except struct.error as exc:
            raise WireError(f"a malformed step message: {exc}") from None
        return kind, (index, _array_from(view, 1 + _STEP.size))
    if kind == STEPPED:
        try:
            reward, terminated, truncated, steps = _STEPPED.unpack_from(view, 1)
        except struct.error as exc:
            raise WireError(f"a malformed step result: {exc}") from None
        return kind, (_array_from(view, 1 + _STEPPED.size), reward, terminated, truncated, steps)
    if kind == ARRAY:
        return kind, _array_from(view, 1)
    if kind == STEPS:
        count, indices, end = _vector_head(view, "I")
        return kind, list(zip(indices, _stacked(view, end, count), strict=True))
    if kind == STEPPEDS:
        count, fields, end = _vector_head(view, "d??Q")
        rewards, terminated = fields[:count], fields[count:2 * count]
        truncated, used = fields[2 * count:3 * count], fields[3 * count:]
        return kind, list(zip(_stacked(view, end, count), rewards, terminated, truncated, used, strict=True))
    if kind == GENERAL:
        return kind, decode(view)
    raise WireError("not a message of this codec (unknown kind)")


def encode(message: Any) -> bytes:
    """``message`` as bytes of a general message (see the module's docstring for what it
    may hold); read it back with :func:`decode` or :func:`decode_any`."""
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
    return b"".join([GENERAL, _LENGTH.pack(len(header)), header, _LENGTH.pack(len(table)), table, *buffers])


def decode(data: bytes | memoryview) -> Any:
    """The general message that :func:`encode` made of ``data``; :class:`WireError` for
    anything else."""
    try:
        view = memoryview(data)
        if bytes(view[:1]) != GENERAL:
            raise WireError("not a general message")
        view = view[1:]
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
