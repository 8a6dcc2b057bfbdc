"""The MCAP recorder: JSON topics, camera images and 3-D scenes, crash-safe and rotated.

Threads: the caller's thread does only cheap work (validate, serialise JSON, keep a
reference to an image) and puts the message on a queue; one writer thread owns the MCAP
file, encodes images (JPEG / 16-bit PNG; OpenCV releases the GIL), builds Foxglove
messages and writes. Any thread may call the ``write*`` methods.

Crash safety (``kill -9`` loses at most ``flush_interval_s`` plus a tick of data):

- the mcap writer keeps the open chunk in memory, so the writer thread closes the chunk
  and flushes the file to the OS at most ``flush_interval_s`` (0.1 s) after the first
  message it holds, whether or not more messages come; chunks are also capped at
  ``chunk_size_bytes`` (64 KiB). Data handed to the OS survives the process being
  killed; it is fsync'ed to the disk when a segment is closed;
- segments rotate by size (``rotate_bytes``) and by wall-clock age (``rotate_s``):
  ``<stem>-0001.mcap``, ``<stem>-0002.mcap``, ... each one a complete MCAP file once
  rotated away from, so a crash can only leave the last segment unfinished;
- the segment being written is ``flock``-ed; a new recorder in the same directory repairs
  every unfinished segment nobody holds (the original is kept as ``NAME.unfinished``).

Times: a message's log time is the caller's ``t_s`` (the shift clock, which may be a
simulated clock starting at 0) in nanoseconds; its publish time is the wall clock
(Unix ns) when ``write*`` was called.

Example::

    with Recorder(RecorderConfig(path="logs")) as rec:
        rec.write("/faults", {"t_s": 1.5, "kind": "estop", ...}, t_s=1.5)
        rec.write_image("/hal/camera/color", frame.color, t_s=frame.t_s)
        rec.write_scene("/perception/scene", scene, t_s=2.0)
"""

from __future__ import annotations

import atexit
import contextlib
import fcntl
import json
import math
import os
import queue
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any

import cv2
import numpy as np
import numpy.typing as npt
from mcap.writer import CompressionType, Writer

from core.frames import Frame
from core.scene import Scene
from logbook import files, topics, wellknown
from logbook.errors import (
    LogbookConfigError,
    LogReadError,
    PayloadError,
    RecorderClosedError,
    RecorderFailedError,
)
from logbook.jsonsafe import dumps
from logbook.repair import RepairResult, repair_in_place

LIBRARY = "shelfmate-logbook"
COMPRESSIONS = ("none", "zstd", "lz4")
MAX_FLUSH_INTERVAL_S = 0.25


@dataclass(frozen=True, kw_only=True)
class RecorderConfig:
    """Where and how to record.

    Attributes:
        path: a directory (segments ``<stem>-NNNN.mcap`` in it, the stem ``stem`` or
            ``shift-YYYYMMDD-HHMMSS`` in UTC), or a file name ending in ``.mcap`` whose
            stem names the segments (``logs/demo.mcap`` -> ``logs/demo-0001.mcap``, ...).
        stem: segment stem in directory mode (default: from the start time).
        flush_interval_s: longest time a message waits in memory, (0, 0.25] s.
        chunk_size_bytes: the writer closes a chunk once it holds this much, >= 1024.
        rotate_bytes: start a new segment at this size (None: never), >= chunk size.
        rotate_s: start a new segment after this many wall-clock seconds (None: never).
        compression: chunk compression, "none", "zstd" or "lz4" (the last two need the
            ``zstandard`` / ``lz4`` package).
        jpeg_quality: colour images, 1-100.
        color_format: "jpeg" (small) or "png" (lossless: what a replay needs to take
            the same decisions from the same pixels).
        png_compression: depth (and PNG colour) images, 0-9 (0 fastest).
        max_pending_images: images waiting for the writer thread beyond this are dropped
            (counted in :meth:`Recorder.stats`): a slow disk never stalls the tree.
        repair_unfinished: repair unfinished segments found in the directory on start.
        overwrite: replace existing segments of an explicitly named stem (else refuse).
        fsync_on_close: fsync each segment when it is closed (rotation and close).
        log_panel: mirror /faults and /dialogue as ``foxglove.Log`` on /log.
        check_payloads: check each JSON payload against its schema (tests; costs time).
        metadata: extra key-value pairs for each segment's ``shelfmate.recording`` record.
    """

    path: str | Path
    stem: str | None = None
    flush_interval_s: float = 0.1
    chunk_size_bytes: int = 64 * 1024
    rotate_bytes: int | None = 512 * 1024 * 1024
    rotate_s: float | None = 3600.0
    compression: str = "none"
    jpeg_quality: int = 90
    color_format: str = "jpeg"
    png_compression: int = 1
    max_pending_images: int = 8
    repair_unfinished: bool = True
    overwrite: bool = False
    fsync_on_close: bool = True
    log_panel: bool = True
    check_payloads: bool = False
    metadata: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not str(self.path):
            raise LogbookConfigError("path must name a directory or a .mcap file")
        object.__setattr__(self, "path", Path(self.path))
        if self.stem is not None and (not self.stem or "/" in self.stem):
            raise LogbookConfigError(f"stem must be a plain file name stem, got {self.stem!r}")
        if not 0 < self.flush_interval_s <= MAX_FLUSH_INTERVAL_S:
            raise LogbookConfigError(
                f"flush_interval_s must be within (0, {MAX_FLUSH_INTERVAL_S}] s, "
                f"got {self.flush_interval_s}"
            )
        if self.chunk_size_bytes < 1024:
            raise LogbookConfigError(
                f"chunk_size_bytes must be >= 1024, got {self.chunk_size_bytes}"
            )
        if self.rotate_bytes is not None and self.rotate_bytes < self.chunk_size_bytes:
            raise LogbookConfigError(
                f"rotate_bytes must be None or >= chunk_size_bytes ({self.chunk_size_bytes}), "
                f"got {self.rotate_bytes}"
            )
        if self.rotate_s is not None and not self.rotate_s > 0:
            raise LogbookConfigError(f"rotate_s must be None or > 0, got {self.rotate_s}")
        if self.compression not in COMPRESSIONS:
            raise LogbookConfigError(
                f"compression must be one of {', '.join(COMPRESSIONS)}, got {self.compression!r}"
            )
        if self.compression != "none":
            module = {"zstd": "zstandard", "lz4": "lz4"}[self.compression]
            try:
                __import__(module)
            except ImportError as e:
                raise LogbookConfigError(
                    f"compression={self.compression!r} needs the {module!r} package "
                    f"(pip install {module}); use compression='none'"
                ) from e
        if self.color_format not in ("jpeg", "png"):
            raise LogbookConfigError(f"color_format must be jpeg or png, got {self.color_format!r}")
        if not 1 <= self.jpeg_quality <= 100:
            raise LogbookConfigError(f"jpeg_quality must be within 1-100, got {self.jpeg_quality}")
        if not 0 <= self.png_compression <= 9:
            raise LogbookConfigError(
                f"png_compression must be within 0-9, got {self.png_compression}"
            )
        if self.max_pending_images < 1:
            raise LogbookConfigError(
                f"max_pending_images must be >= 1, got {self.max_pending_images}"
            )
        for k, v in self.metadata.items():
            if not isinstance(k, str) or not isinstance(v, str):
                raise LogbookConfigError(f"metadata must map str to str, got {k!r}: {v!r}")

    @property
    def file_mode(self) -> bool:
        return Path(self.path).suffix == ".mcap"

    @property
    def directory(self) -> Path:
        p = Path(self.path)
        return p.parent if self.file_mode else p


@dataclass
class RecorderStats:
    """Counters of a recorder (a snapshot)."""

    messages: dict[str, int]
    segments: list[Path]
    bytes_written: int
    flushes: int
    max_flush_ms: float
    images_dropped: int
    encode_errors: int
    last_encode_error: str | None

    def to_json(self) -> dict[str, Any]:
        return {
            "messages": dict(sorted(self.messages.items())),
            "segments": [str(p) for p in self.segments],
            "bytes_written": self.bytes_written,
            "flushes": self.flushes,
            "max_flush_ms": round(self.max_flush_ms, 3),
            "images_dropped": self.images_dropped,
            "encode_errors": self.encode_errors,
            "last_encode_error": self.last_encode_error,
        }


# Queue item kinds.
_JSON, _COLOR, _DEPTH, _SCENE, _LOG, _FLUSH, _STOP = range(7)


@dataclass(slots=True)
class _Item:
    kind: int
    topic: str = ""
    log_ns: int = 0
    pub_ns: int = 0
    data: Any = None
    schema: tuple[str, str, bytes] | None = None
    frame_id: str = ""
    done: threading.Event | None = None


_WELL_KNOWN_SCHEMAS: dict[str, tuple[str, str, bytes]] = {}


def _well_known(name: str) -> tuple[str, str, bytes]:
    if name not in _WELL_KNOWN_SCHEMAS:
        _WELL_KNOWN_SCHEMAS[name] = wellknown.schema(name)
    return _WELL_KNOWN_SCHEMAS[name]


def _log_ns(t_s: float, topic: str) -> int:
    if not isinstance(t_s, int | float) or not math.isfinite(t_s) or t_s < 0:
        raise PayloadError(f"{topic}: t_s must be a finite number >= 0 s, got {t_s!r}")
    return round(t_s * 1e9)


class Recorder:
    """Records topics to rotated MCAP segments. Opens the first segment on construction.

    Raises (on construction):
        FileExistsError: an explicitly named stem already has segments (and not overwrite).
        OSError: the directory cannot be created or written.
    """

    def __init__(self, config: RecorderConfig) -> None:
        self.config = config
        self.directory = config.directory
        self.directory.mkdir(parents=True, exist_ok=True)
        #: Unfinished segments this recorder repaired on start, and the ones it could not.
        self.repaired: list[RepairResult] = []
        self.repair_errors: list[str] = []
        if config.repair_unfinished:
            self._repair_unfinished()
        self.stem = self._choose_stem()
        self._schemas: dict[str, tuple[str, str, bytes]] = {}
        self._registry_lock = threading.Lock()
        self._stats_lock = threading.Lock()
        self._queue: queue.SimpleQueue[_Item] = queue.SimpleQueue()
        self._pending_images = 0
        self._images_dropped = 0
        self._closed = False
        self._failure: BaseException | None = None
        # Writer-thread state.
        self._segments: list[Path] = []
        self._file: IO[bytes] | None = None
        self._writer: Writer | None = None
        self._channels: dict[str, int] = {}
        self._schema_ids: dict[str, int] = {}
        self._sequence: Counter[str] = Counter()
        self._counts: Counter[str] = Counter()
        self._bytes_closed = 0
        self._pending_bytes = 0
        self._segment_messages = 0
        self._segment_opened = 0.0
        self._flushes = 0
        self._max_flush_ms = 0.0
        self._encode_errors = 0
        self._last_encode_error: str | None = None
        self._open_segment()
        self._thread = threading.Thread(target=self._run, name="logbook-writer", daemon=True)
        self._thread.start()
        atexit.register(self._close_at_exit)

    @classmethod
    def open(cls, path: str | Path, **settings: Any) -> Recorder:
        """``Recorder(RecorderConfig(path=path, **settings))``."""
        return cls(RecorderConfig(path=path, **settings))

    # --- public API ----------------------------------------------------------------
    @property
    def stem_path(self) -> Path:
        """``directory / stem``: what :class:`logbook.reader.LogReader` reads as the set."""
        return self.directory / self.stem

    @property
    def segments(self) -> list[Path]:
        """Segment files written so far (the last one is being written)."""
        return list(self._segments)

    def write(
        self,
        topic: str,
        payload: Mapping[str, Any],
        t_s: float,
        *,
        schema: Mapping[str, Any] | None = None,
    ) -> None:
        """Record a JSON message.

        Args:
            topic: a topic of :mod:`logbook.topics`, or any other with ``schema``.
            payload: JSON-able mapping (numpy values, NaN and odd objects are converted).
            t_s: shift-clock time of the message (its log time), seconds >= 0.
            schema: JSON schema for a topic not in :data:`logbook.topics.SCHEMAS`; used
                on the topic's first write (its ``title`` names it).

        Raises:
            PayloadError: unknown topic without schema, a well-known (image/scene) topic,
                bad ``t_s``, or (with ``check_payloads``) a payload off its schema.
            RecorderClosedError, RecorderFailedError.
        """
        self._check_open()
        log_ns = _log_ns(t_s, topic)
        sch = self._json_schema(topic, schema)
        if self.config.check_payloads:
            problems = topics.check_payload(topic, payload, json.loads(sch[2]))
            if problems:
                raise PayloadError(f"{topic}: " + "; ".join(problems))
        data = dumps(payload)
        pub = time.time_ns()
        self._queue.put(_Item(_JSON, topic, log_ns, pub, data, sch))
        if self.config.log_panel and topic in (topics.FAULTS, topics.DIALOGUE):
            self._queue.put(_Item(_LOG, topics.LOG, log_ns, pub, _log_text(topic, payload)))

    def write_image(
        self,
        topic: str,
        image: npt.NDArray[Any],
        t_s: float,
        *,
        frame_id: str = "camera",
        copy: bool = False,
    ) -> bool:
        """Record an image as ``foxglove.CompressedImage``; encoded on the writer thread.

        Args:
            image: (H, W, 3) uint8 RGB -> JPEG; (H, W) float depth in metres or uint16
                millimetres -> 16-bit PNG of millimetres (NaN -> 0).
            copy: copy the array now. By default the recorder keeps a reference until
                its writer thread has encoded the image (within ``flush_interval_s``), so
                the caller must not modify the array afterwards (HAL frames never are);
                pass True for a buffer that is reused. A copy costs the calling thread
                more than the copy itself: NumPy releases the GIL while copying, and
                getting it back from the busy writer thread can take milliseconds.

        Returns:
            False when the image was dropped because too many wait for the writer.

        Raises:
            PayloadError: an array of another shape or dtype, or bad ``t_s``.
        """
        self._check_open()
        log_ns = _log_ns(t_s, topic)
        a = np.asarray(image)
        if a.ndim == 3 and a.shape[2] == 3 and a.dtype == np.uint8:
            kind = _COLOR
        elif a.ndim == 2 and (np.issubdtype(a.dtype, np.floating) or a.dtype == np.uint16):
            kind = _DEPTH
        else:
            raise PayloadError(
                f"{topic}: expected (H, W, 3) uint8 RGB or (H, W) float/uint16 depth, "
                f"got {a.shape} {a.dtype}"
            )
        with self._registry_lock:
            if self._pending_images >= self.config.max_pending_images:
                self._images_dropped += 1
                return False
            self._pending_images += 1
        data = np.array(a, copy=True) if copy else a
        self._queue.put(_Item(kind, topic, log_ns, time.time_ns(), data, frame_id=frame_id))
        return True

    def write_frame(
        self,
        frame: Frame,
        *,
        color_topic: str = topics.CAMERA_COLOR,
        depth_topic: str = topics.CAMERA_DEPTH,
        frame_id: str = "camera",
    ) -> None:
        """Record a HAL frame's colour and depth images at the frame's capture time."""
        self.write_image(color_topic, frame.color, frame.t_s, frame_id=frame_id)
        self.write_image(depth_topic, frame.depth_m, frame.t_s, frame_id=frame_id)

    def write_scene(
        self,
        topic: str,
        scene: Scene,
        t_s: float,
        *,
        frame_id: str = wellknown.SCENE_FRAME,
    ) -> None:
        """Record a scene as ``foxglove.SceneUpdate`` of cubes (built on the writer thread)."""
        self._check_open()
        if not isinstance(scene, Scene):
            raise PayloadError(f"{topic}: expected a core.scene.Scene, got {type(scene).__name__}")
        log_ns = _log_ns(t_s, topic)
        self._queue.put(_Item(_SCENE, topic, log_ns, time.time_ns(), scene, frame_id=frame_id))

    def flush(self, timeout_s: float = 5.0) -> bool:
        """Block until everything written before this call is in the OS's file.

        Returns:
            False if the writer did not confirm within ``timeout_s``.
        """
        self._check_open()
        done = threading.Event()
        self._queue.put(_Item(_FLUSH, done=done))
        ok = done.wait(timeout_s)
        self._raise_failure()
        return ok

    def stats(self) -> RecorderStats:
        """Counters so far (messages per topic as written by the writer thread)."""
        size = self._bytes_closed
        if self._file is not None and self._segments:
            with contextlib.suppress(OSError):
                size += self._segments[-1].stat().st_size
        with self._stats_lock:
            counts = dict(self._counts)
        return RecorderStats(
            messages=counts,
            segments=list(self._segments),
            bytes_written=size,
            flushes=self._flushes,
            max_flush_ms=self._max_flush_ms,
            images_dropped=self._images_dropped,
            encode_errors=self._encode_errors,
            last_encode_error=self._last_encode_error,
        )

    def close(self, timeout_s: float = 30.0) -> None:
        """Write what is queued, finish the segment (summary, footer), fsync, close.

        Idempotent. Raises RecorderFailedError if the writer thread had failed.
        """
        if self._closed:
            return
        self._closed = True
        atexit.unregister(self._close_at_exit)
        self._queue.put(_Item(_STOP))
        self._thread.join(timeout_s)
        self._raise_failure()

    def _close_at_exit(self) -> None:
        try:
            self.close()
        except RecorderFailedError as e:
            print(f"shelfmate logbook: {e}", file=sys.stderr)

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- caller-side helpers ---------------------------------------------------------
    def _check_open(self) -> None:
        if self._closed:
            raise RecorderClosedError("the recorder is closed")
        self._raise_failure()

    def _raise_failure(self) -> None:
        if self._failure is not None:
            raise RecorderFailedError(
                f"the logbook writer failed: {self._failure}"
            ) from self._failure

    def _json_schema(self, topic: str, schema: Mapping[str, Any] | None) -> tuple[str, str, bytes]:
        cached = self._schemas.get(topic)
        if cached is not None:
            return cached
        if topic in topics.WELL_KNOWN:
            raise PayloadError(
                f"{topic} carries {topics.WELL_KNOWN[topic]}; use write_image / write_scene"
            )
        if topic in topics.SCHEMAS:
            name, sch = topics.SCHEMAS[topic]
        elif schema is not None:
            sch = dict(schema)
            name = str(sch.get("title") or "shelfmate" + topic.replace("/", "."))
        else:
            raise PayloadError(
                f"{topic}: no schema known for this topic; pass schema= on its first write "
                f"(known topics: {', '.join(topics.SCHEMAS)})"
            )
        entry = (name, "jsonschema", json.dumps(sch, separators=(",", ":")).encode())
        with self._registry_lock:
            self._schemas.setdefault(topic, entry)
        return self._schemas[topic]

    def _repair_unfinished(self) -> None:
        for p in files.unfinished_segments(self.directory):
            try:
                self.repaired.append(repair_in_place(p))
            except (LogReadError, OSError) as e:
                self.repair_errors.append(f"{p}: {e}")

    def _choose_stem(self) -> str:
        cfg = self.config
        explicit = Path(cfg.path).stem if cfg.file_mode else cfg.stem
        if explicit is not None:
            existing = files.stem_segments(self.directory, explicit)
            if existing and not cfg.overwrite:
                raise FileExistsError(
                    f"{self.directory}: segments of {explicit!r} exist ({existing[0].name}, ...); "
                    "choose another name, record into a directory, or pass overwrite=True"
                )
            for p in existing:
                p.unlink()
            return explicit
        base = "shift-" + datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
        stem, n = base, 1
        while files.stem_segments(self.directory, stem):
            n += 1
            stem = f"{base}_{n}"
        return stem

    # --- writer thread -------------------------------------------------------------
    def _open_segment(self) -> None:
        n = len(self._segments) + 1
        path = files.segment_path(self.directory, self.stem, n)
        f = path.open("xb")
        fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        compression = {
            "none": CompressionType.NONE,
            "zstd": CompressionType.ZSTD,
            "lz4": CompressionType.LZ4,
        }[self.config.compression]
        w = Writer(f, chunk_size=self.config.chunk_size_bytes, compression=compression)
        w.start(library=LIBRARY)
        w.add_metadata(
            "shelfmate.recording",
            {
                "stem": self.stem,
                "segment": str(n),
                "started_utc": datetime.now(UTC).isoformat(timespec="milliseconds"),
                "log_time": "shift clock t_s in ns",
                "publish_time": "wall clock, Unix ns",
                **self.config.metadata,
            },
        )
        w.flush()  # type: ignore[no-untyped-call]
        self._segments.append(path)
        self._file, self._writer = f, w
        self._channels.clear()
        self._schema_ids.clear()
        self._pending_bytes = 0
        self._segment_messages = 0
        self._segment_opened = time.monotonic()

    def _close_segment(self) -> None:
        f, w = self._file, self._writer
        if f is None or w is None:
            return
        self._file = self._writer = None
        try:
            w.finish()  # type: ignore[no-untyped-call]
            f.flush()
            if self.config.fsync_on_close:
                os.fsync(f.fileno())
            self._bytes_closed += f.tell()
        finally:
            f.close()  # releases the flock

    def _run(self) -> None:
        interval = self.config.flush_interval_s
        oldest: float | None = None  # monotonic time of the oldest unflushed message
        stopping = False
        while not stopping:
            timeout = None if oldest is None else max(0.0, oldest + interval - time.monotonic())
            if self.config.rotate_s is not None and self._segment_messages:
                age_left = self._segment_opened + self.config.rotate_s - time.monotonic()
                timeout = (
                    max(0.0, age_left) if timeout is None else min(timeout, max(0.0, age_left))
                )
            try:
                item = self._queue.get(timeout=timeout)
            except queue.Empty:
                item = None
            if item is not None:
                if item.kind == _STOP:
                    stopping = True
                elif item.kind == _FLUSH:
                    self._guarded(self._flush)
                    oldest = None
                    assert item.done is not None
                    item.done.set()
                    continue
                elif self._failure is None:
                    if self._guarded(self._handle, item) and oldest is None:
                        oldest = time.monotonic()
                else:
                    self._release(item)
            now = time.monotonic()
            if oldest is not None and now - oldest >= interval:
                self._guarded(self._flush)
                oldest = None
            if self._rotation_due(now):
                self._guarded(self._rotate)
                oldest = None
        # Drain what is left (messages put before close()), then finish the segment.
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                break
            if item.kind == _FLUSH and item.done is not None:
                item.done.set()
            elif item.kind not in (_STOP, _FLUSH) and self._failure is None:
                self._guarded(self._handle, item)
        self._guarded(self._close_segment)

    def _guarded(self, fn: Callable[..., None], *args: Any) -> bool:
        """Run a writer step; a failure stops all writing and is re-raised to callers."""
        try:
            fn(*args)
        except Exception as e:  # noqa: BLE001 - the writer thread must report, not die silently
            if self._failure is None:
                self._failure = e
            return False
        return True

    def _release(self, item: _Item) -> None:
        if item.kind in (_COLOR, _DEPTH):
            with self._registry_lock:
                self._pending_images -= 1

    def _rotation_due(self, now: float) -> bool:
        if self._failure is not None or self._writer is None or not self._segment_messages:
            return False
        cfg = self.config
        if cfg.rotate_s is not None and now - self._segment_opened >= cfg.rotate_s:
            return True
        if cfg.rotate_bytes is not None and self._file is not None:
            return self._file.tell() + self._pending_bytes >= cfg.rotate_bytes
        return False

    def _rotate(self) -> None:
        self._close_segment()
        self._open_segment()

    def _flush(self) -> None:
        if self._writer is None:
            return
        t0 = time.perf_counter()
        self._writer.flush()  # type: ignore[no-untyped-call]  # closes the open chunk and flushes the file object
        ms = (time.perf_counter() - t0) * 1e3
        self._flushes += 1
        self._max_flush_ms = max(self._max_flush_ms, ms)
        self._pending_bytes = 0

    def _handle(self, item: _Item) -> None:
        try:
            encoded = self._encode(item)
        except (ValueError, TypeError, cv2.error) as e:
            self._encode_errors += 1
            self._last_encode_error = f"{item.topic}: {e}"
            return
        finally:
            self._release(item)
        schema, encoding, data = encoded
        w = self._writer
        assert w is not None
        channel = self._channels.get(item.topic)
        if channel is None:
            sid = self._schema_ids.get(schema[0])
            if sid is None:
                sid = w.register_schema(*schema)
                self._schema_ids[schema[0]] = sid
            channel = w.register_channel(item.topic, encoding, sid)
            self._channels[item.topic] = channel
        self._sequence[item.topic] += 1
        w.add_message(
            channel,
            log_time=item.log_ns,
            data=data,
            publish_time=item.pub_ns,
            sequence=self._sequence[item.topic],
        )
        with self._stats_lock:
            self._counts[item.topic] += 1
        self._segment_messages += 1
        self._pending_bytes += len(data) + 40

    def _encode(self, item: _Item) -> tuple[tuple[str, str, bytes], str, bytes]:
        t_s = item.log_ns / 1e9
        if item.kind == _JSON:
            assert item.schema is not None
            return item.schema, "json", item.data
        if item.kind == _COLOR:
            fmt = self.config.color_format
            if fmt == "png":
                img = wellknown.encode_color_png(item.data, self.config.png_compression)
            else:
                img = wellknown.encode_color(item.data, self.config.jpeg_quality)
            data = wellknown.compressed_image(img, fmt, t_s, item.frame_id)
            return _well_known("foxglove.CompressedImage"), "protobuf", data
        if item.kind == _DEPTH:
            png = wellknown.encode_depth(item.data, self.config.png_compression)
            data = wellknown.compressed_image(png, "png", t_s, item.frame_id)
            return _well_known("foxglove.CompressedImage"), "protobuf", data
        if item.kind == _SCENE:
            data = wellknown.scene_update(item.data, t_s, item.frame_id)
            return _well_known("foxglove.SceneUpdate"), "protobuf", data
        if item.kind == _LOG:
            text, level, name = item.data
            return (
                _well_known("foxglove.Log"),
                "protobuf",
                wellknown.log_line(text, level, name, t_s),
            )
        raise ValueError(f"unknown queue item kind {item.kind}")


def _log_text(topic: str, payload: Mapping[str, Any]) -> tuple[str, str, str]:
    """(text, level, name) of the foxglove.Log line mirroring a /faults or /dialogue message."""
    if topic == topics.FAULTS:
        state = payload.get("state", "")
        level = "error" if state == "raised" else "info"
        return f"{payload.get('kind')} {state}: {payload.get('message', '')}", level, "faults"
    who = payload.get("source", "")
    return f"{payload.get('kind')} ({who}): {payload.get('text', '')}", "info", "dialogue"
