"""Decode protobuf messages to dicts using the FileDescriptorSet stored in the MCAP schema.

The recorder writes Foxglove's well-known messages with foxglove-sdk (which encodes
protobuf but does not decode it), and the protobuf runtime is not a dependency, so the
reader decodes the wire format itself, driven by the schema record's descriptors. Enums
stay integers; fields missing on the wire (proto3 defaults) get their default value,
message fields ``None``.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Any

_VARINT, _I64, _LEN, _I32 = 0, 1, 2, 5
_REPEATED = 3
_DOUBLE, _FLOAT, _INT64, _UINT64, _INT32, _FIXED64, _FIXED32, _BOOL = 1, 2, 3, 4, 5, 6, 7, 8
_STRING, _MESSAGE, _BYTES, _UINT32, _ENUM = 9, 11, 12, 13, 14
_SFIXED32, _SFIXED64, _SINT32, _SINT64 = 15, 16, 17, 18
_FIXED = {_DOUBLE: "<d", _FLOAT: "<f", _FIXED64: "<Q", _FIXED32: "<I"}
_FIXED |= {_SFIXED32: "<i", _SFIXED64: "<q"}


class ProtoDecodeError(ValueError):
    """Bytes that do not parse as the named message."""


@dataclass(frozen=True)
class _Field:
    name: str
    type: int
    repeated: bool
    type_name: str  # fully qualified, without the leading dot


def _varint(buf: bytes, i: int) -> tuple[int, int]:
    shift = result = 0
    while True:
        if i >= len(buf):
            raise ProtoDecodeError("truncated varint")
        b = buf[i]
        i += 1
        result |= (b & 0x7F) << shift
        if not b & 0x80:
            return result, i
        shift += 7
        if shift > 70:
            raise ProtoDecodeError("varint too long")


def _fields(buf: bytes) -> list[tuple[int, int, Any]]:
    """(field number, wire type, raw value) in wire order."""
    out: list[tuple[int, int, Any]] = []
    i = 0
    while i < len(buf):
        key, i = _varint(buf, i)
        number, wire = key >> 3, key & 7
        value: Any
        if wire == _VARINT:
            value, i = _varint(buf, i)
        elif wire == _I64:
            value, i = buf[i : i + 8], i + 8
        elif wire == _I32:
            value, i = buf[i : i + 4], i + 4
        elif wire == _LEN:
            n, i = _varint(buf, i)
            value, i = buf[i : i + n], i + n
        else:
            raise ProtoDecodeError(f"unsupported wire type {wire}")
        if i > len(buf):
            raise ProtoDecodeError("truncated field")
        out.append((number, wire, value))
    return out


class Descriptors:
    """Message layouts from a serialized ``google.protobuf.FileDescriptorSet``."""

    def __init__(self, file_descriptor_set: bytes) -> None:
        self.messages: dict[str, dict[int, _Field]] = {}
        for number, _, raw in _fields(file_descriptor_set):
            if number == 1:
                self._file(raw)

    def _file(self, raw: bytes) -> None:
        package = ""
        types: list[bytes] = []
        for number, _, value in _fields(raw):
            if number == 2:
                package = value.decode()
            elif number == 4:
                types.append(value)
        for t in types:
            self._message(t, package)

    def _message(self, raw: bytes, scope: str) -> None:
        name, fields, nested = "", {}, []
        for number, _, value in _fields(raw):
            if number == 1:
                name = value.decode()
            elif number == 2:
                f = self._field(value)
                fields[f[0]] = f[1]
            elif number == 3:
                nested.append(value)
        full = f"{scope}.{name}" if scope else name
        self.messages[full] = fields
        for n in nested:
            self._message(n, full)

    @staticmethod
    def _field(raw: bytes) -> tuple[int, _Field]:
        name, number, label, ftype, type_name = "", 0, 1, 0, ""
        for n, _, value in _fields(raw):
            if n == 1:
                name = value.decode()
            elif n == 3:
                number = value
            elif n == 4:
                label = value
            elif n == 5:
                ftype = value
            elif n == 6:
                type_name = value.decode().lstrip(".")
        return number, _Field(name, ftype, label == _REPEATED, type_name)

    def decode(self, message_name: str, data: bytes) -> dict[str, Any]:
        """The message as a dict keyed by field name.

        Raises:
            ProtoDecodeError: unknown message name or malformed bytes.
        """
        layout = self.messages.get(message_name)
        if layout is None:
            raise ProtoDecodeError(f"no descriptor for {message_name}")
        out: dict[str, Any] = {}
        for f in layout.values():
            out[f.name] = [] if f.repeated else _default(f.type)
        try:
            for number, wire, raw in _fields(data):
                if number not in layout:
                    continue
                f = layout[number]
                if f.repeated and wire == _LEN and f.type not in (_STRING, _BYTES, _MESSAGE):
                    out[f.name].extend(self._packed(f, raw))
                    continue
                value = self._scalar(f, wire, raw)
                if f.repeated:
                    out[f.name].append(value)
                else:
                    out[f.name] = value
        except (struct.error, UnicodeDecodeError, IndexError) as e:
            raise ProtoDecodeError(f"{message_name}: {e}") from e
        return out

    def _scalar(self, f: _Field, wire: int, raw: Any) -> Any:
        t = f.type
        if t == _MESSAGE:
            return self.decode(f.type_name, raw)
        if t == _STRING:
            return bytes(raw).decode("utf-8")
        if t == _BYTES:
            return bytes(raw)
        if t in _FIXED:
            return struct.unpack(_FIXED[t], raw)[0]
        if t == _BOOL:
            return bool(raw)
        if t in (_SINT32, _SINT64):
            return (raw >> 1) ^ -(raw & 1)
        if t in (_INT32, _INT64) and raw >= 1 << 63:
            return raw - (1 << 64)
        if wire != _VARINT:
            raise ProtoDecodeError(f"field {f.name}: unexpected wire type {wire}")
        return raw

    def _packed(self, f: _Field, raw: bytes) -> list[Any]:
        values: list[Any] = []
        if f.type in _FIXED:
            fmt = _FIXED[f.type]
            size = struct.calcsize(fmt)
            return [v[0] for v in struct.iter_unpack(fmt, raw[: len(raw) // size * size])]
        i = 0
        while i < len(raw):
            v, i = _varint(raw, i)
            values.append(self._scalar(f, _VARINT, v))
        return values


def _default(t: int) -> Any:
    if t == _MESSAGE:
        return None
    if t == _STRING:
        return ""
    if t == _BYTES:
        return b""
    if t == _BOOL:
        return False
    if t in (_DOUBLE, _FLOAT):
        return 0.0
    return 0
