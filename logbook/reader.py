"""Read a log: finished or not, one segment or a rotated set, as (topic, t_s, payload) tuples.

Reading is sequential (mcap's StreamReader, the engine of ``NonSeekingReader``), in file
order, and never needs the summary section, so a segment cut off by ``kill -9`` reads up
to its last complete chunk. Chunks are CRC-checked: a half-written chunk is dropped
whole, never yielded in part. Payloads are decoded: JSON topics to dicts, Foxglove
protobuf topics to dicts via their schema's descriptors (an image's ``data`` stays the
compressed bytes; :func:`logbook.wellknown.decode_image` decodes it).

Example::

    reader = LogReader("logs/shift-20250101-120000")   # a stem: all its segments
    for topic, t_s, payload in reader:
        ...
    print(reader.info.truncated, reader.info.message_counts)
"""

from __future__ import annotations

import json
import struct
from collections import Counter
from collections.abc import Collection, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from mcap.exceptions import EndOfFile, InvalidMagic, McapError, RecordLengthLimitExceeded
from mcap.records import Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import CRCValidationError, StreamReader

from logbook import files
from logbook.errors import LogReadError
from logbook.protowire import Descriptors, ProtoDecodeError


class LogMessage(NamedTuple):
    """One decoded message: topic, log time in seconds (shift clock), payload."""

    topic: str
    t_s: float
    payload: dict[str, Any]


@dataclass(frozen=True)
class RawMessage:
    """One message as stored, with its schema and channel records (for copying)."""

    schema: Schema | None
    channel: Channel
    message: Message
    segment: int  # index of the segment in the set

    @property
    def topic(self) -> str:
        return str(self.channel.topic)


@dataclass
class SegmentInfo:
    path: Path
    size_bytes: int
    finished: bool = False  # ends with a footer and the magic
    truncated: bool = False  # reading stopped at a cut-off or damaged record
    error: str | None = None
    messages: int = 0
    metadata: list[Metadata] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        return {
            "path": str(self.path),
            "size_bytes": self.size_bytes,
            "finished": self.finished,
            "truncated": self.truncated,
            "error": self.error,
            "messages": self.messages,
        }


@dataclass
class LogInfo:
    """What a full pass over a log found."""

    segments: list[SegmentInfo]
    message_counts: dict[str, int]
    undecodable: int = 0
    first_t_s: float | None = None
    last_t_s: float | None = None

    @property
    def paths(self) -> list[Path]:
        return [s.path for s in self.segments]

    @property
    def complete(self) -> bool:
        """Every segment finished (has its footer) and read to the end without error."""
        return all(s.finished and not s.truncated for s in self.segments)

    @property
    def truncated(self) -> bool:
        """Some segment was cut off (no footer, or damaged): messages at its end are lost."""
        return not self.complete

    @property
    def messages(self) -> int:
        return sum(self.message_counts.values())

    def to_json(self) -> dict[str, Any]:
        return {
            "complete": self.complete,
            "truncated": self.truncated,
            "messages": self.messages,
            "message_counts": dict(sorted(self.message_counts.items())),
            "undecodable": self.undecodable,
            "first_t_s": self.first_t_s,
            "last_t_s": self.last_t_s,
            "segments": [s.to_json() for s in self.segments],
        }


_READ_ERRORS = (McapError, struct.error, ValueError, EOFError, IndexError, KeyError)


def scan_segment(path: Path, info: SegmentInfo, index: int = 0) -> Iterator[RawMessage]:
    """The messages of one segment in file order; fills ``info`` as it goes.

    Raises:
        LogReadError: the file is not an MCAP file at all.
    """
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    with path.open("rb") as f:
        if info.size_bytes == 0:
            info.truncated, info.error = True, "empty file"
            return
        reader = StreamReader(f, validate_crcs=True, record_size_limit=max(info.size_bytes, 1))
        records = reader.records
        seen_any = False
        while True:
            try:
                record = next(records)
            except StopIteration:
                break
            except InvalidMagic as e:
                if not seen_any:
                    raise LogReadError(f"{path}: not an MCAP file") from e
                info.truncated, info.error = True, f"bad magic after the footer: {e}"
                return
            except _READ_ERRORS as e:
                info.truncated, info.error = True, _why(e)
                return
            seen_any = True
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Metadata):
                info.metadata.append(record)
            elif isinstance(record, Footer):
                info.finished = True
            elif isinstance(record, Message):
                channel = channels.get(record.channel_id)
                if channel is None:
                    info.truncated, info.error = (
                        True,
                        f"message on unknown channel {record.channel_id}",
                    )
                    return
                info.messages += 1
                yield RawMessage(schemas.get(channel.schema_id), channel, record, index)


def _why(e: BaseException) -> str:
    """Where and why sequential reading stopped, in words."""
    if isinstance(e, EndOfFile | struct.error | RecordLengthLimitExceeded):
        return f"cut off: the file ends inside a record ({type(e).__name__})"
    if isinstance(e, CRCValidationError):
        return "cut off or damaged: a chunk fails its CRC"
    text = str(e)
    return f"damaged: {type(e).__name__}: {text}" if text else f"damaged: {type(e).__name__}"


class LogReader:
    """Reads one segment or a rotated set of segments, in segment order.

    Args:
        path: a segment file, a stem (all ``<stem>-NNNN.mcap``), a directory with one
            recording, or an explicit sequence of segment files.
        topics: only these topics (all when None).
    """

    def __init__(
        self, path: str | Path | Sequence[str | Path], *, topics: Collection[str] | None = None
    ) -> None:
        if isinstance(path, str | Path):
            self.paths = files.resolve(path)
        else:
            self.paths = [Path(p) for p in path]
            if not self.paths:
                raise LogReadError("no segments given")
        self.topics = set(topics) if topics is not None else None
        self._info: LogInfo | None = None

    @property
    def info(self) -> LogInfo:
        """What a full pass found (makes the pass if none has run yet)."""
        if self._info is None:
            for _ in self.raw():
                pass
        assert self._info is not None
        return self._info

    def raw(self) -> Iterator[RawMessage]:
        """Every message as stored, all topics; sets :attr:`info` when the pass ends."""
        segments = [SegmentInfo(p, p.stat().st_size) for p in self.paths]
        counts: Counter[str] = Counter()
        first: float | None = None
        last: float | None = None
        for i, (p, seg) in enumerate(zip(self.paths, segments, strict=True)):
            for m in scan_segment(p, seg, i):
                counts[m.topic] += 1
                t = m.message.log_time / 1e9
                first = t if first is None else min(first, t)
                last = t if last is None else max(last, t)
                yield m
        self._info = LogInfo(segments, dict(counts), 0, first, last)

    def __iter__(self) -> Iterator[LogMessage]:
        descriptors: dict[tuple[int, int], Descriptors] = {}
        undecodable = 0
        for m in self.raw():
            if self.topics is not None and m.topic not in self.topics:
                continue
            try:
                payload = decode(m, descriptors)
            except (ValueError, ProtoDecodeError):
                undecodable += 1
                continue
            yield LogMessage(m.topic, m.message.log_time / 1e9, payload)
        if self._info is not None:
            self._info.undecodable = undecodable


def decode(
    m: RawMessage, cache: dict[tuple[int, int], Descriptors] | None = None
) -> dict[str, Any]:
    """The payload of a stored message as a dict.

    Raises:
        ValueError: the bytes do not decode with the channel's encoding.
    """
    enc = m.channel.message_encoding
    if enc == "json":
        value = json.loads(m.message.data)
        if not isinstance(value, dict):
            raise ValueError(f"{m.topic}: JSON payload is not an object")
        return value
    if enc == "protobuf" and m.schema is not None:
        key = (m.segment, m.schema.id)
        cache = {} if cache is None else cache
        if key not in cache:
            cache[key] = Descriptors(m.schema.data)
        return cache[key].decode(m.schema.name, m.message.data)
    return {"encoding": enc, "data": bytes(m.message.data)}


def read_log(
    path: str | Path | Sequence[str | Path], topics: Collection[str] | None = None
) -> Iterator[LogMessage]:
    """(topic, t_s, payload) for every readable message, in file order."""
    return iter(LogReader(path, topics=topics))


def log_info(path: str | Path | Sequence[str | Path]) -> LogInfo:
    """Complete or truncated, message counts per topic, segments (reads the whole log)."""
    return LogReader(path).info


def messages_by_topic(
    messages: Iterable[LogMessage],
) -> dict[str, list[LogMessage]]:
    out: dict[str, list[LogMessage]] = {}
    for m in messages:
        out.setdefault(m.topic, []).append(m)
    return out
