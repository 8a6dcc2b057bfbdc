"""Log files on disk: segment names, finding a recording's segments, spotting unfinished ones.

A recording is a set of segments ``<stem>-0001.mcap``, ``<stem>-0002.mcap``, ... in one
directory. A segment is *finished* when it ends with a Footer record and the MCAP magic
(the writer's ``finish()`` ran); a process killed mid-shift leaves its last segment
unfinished, and the next recording in that directory repairs it (logbook.repair).

While a recorder writes a segment it holds an exclusive ``flock`` on it, so a second
process never repairs a segment that is still being written.
"""

from __future__ import annotations

import fcntl
import re
from pathlib import Path

from logbook.errors import LogReadError

MAGIC = bytes([137, 77, 67, 65, 80, 48, 13, 10])
_FOOTER_OPCODE = 0x02
_FOOTER_RECORD_LEN = 1 + 8 + 8 + 8 + 4  # opcode, length, summary start, offset start, crc
_SEGMENT = re.compile(r"^(?P<stem>.+)-(?P<n>\d{4,})\.mcap$")


def segment_path(directory: Path, stem: str, n: int) -> Path:
    return directory / f"{stem}-{n:04d}.mcap"


def parse_segment(path: Path) -> tuple[str, int] | None:
    """(stem, number) of a segment file name, or None if the name is not a segment's."""
    m = _SEGMENT.match(path.name)
    return (m["stem"], int(m["n"])) if m else None


def stem_segments(directory: Path, stem: str) -> list[Path]:
    """The stem's segments in the directory, in segment order."""
    found = []
    for p in directory.glob(f"{glob_escape(stem)}-*.mcap"):
        parsed = parse_segment(p)
        if parsed is not None and parsed[0] == stem:
            found.append((parsed[1], p))
    return [p for _, p in sorted(found)]


def glob_escape(text: str) -> str:
    return re.sub(r"([*?\[])", r"[\1]", text)


def resolve(path: str | Path) -> list[Path]:
    """The segment files a path names, in order.

    - an existing file: that file alone;
    - a stem (``logs/shift`` or ``logs/shift.mcap`` when ``logs/shift-0001.mcap``... exist):
      all its segments;
    - a directory holding the segments of exactly one stem: those segments.

    Raises:
        LogReadError: nothing to read there, or a directory with several recordings.
    """
    p = Path(path)
    if p.is_file():
        return [p]
    if p.is_dir():
        stems = sorted({s[0] for f in p.glob("*.mcap") if (s := parse_segment(f))})
        if len(stems) == 1:
            return stem_segments(p, stems[0])
        if not stems:
            raise LogReadError(f"{p}: no MCAP segments in this directory")
        raise LogReadError(f"{p}: several recordings here; name one of: {', '.join(stems)}")
    stem = p.name.removesuffix(".mcap")
    segments = stem_segments(p.parent, stem) if p.parent.is_dir() else []
    if not segments:
        raise LogReadError(f"{p}: no such file, and no segments {stem}-NNNN.mcap beside it")
    return segments


def is_finished(path: Path) -> bool:
    """True when the file ends with a Footer record followed by the MCAP magic."""
    try:
        with path.open("rb") as f:
            f.seek(0, 2)
            size = f.tell()
            tail_len = _FOOTER_RECORD_LEN + len(MAGIC)
            if size < 2 * len(MAGIC) + tail_len:
                return False
            f.seek(size - tail_len)
            tail = f.read(tail_len)
            f.seek(0)
            head = f.read(len(MAGIC))
    except OSError:
        return False
    return head == MAGIC and tail[-len(MAGIC) :] == MAGIC and tail[0] == _FOOTER_OPCODE


def in_use(path: Path) -> bool:
    """True when another open file description holds the writer's lock on ``path``."""
    try:
        with path.open("rb") as f:
            try:
                fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                return True
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)
    except OSError:
        return False
    return False


def unfinished_segments(directory: Path) -> list[Path]:
    """MCAP files in the directory that no writer holds and that have no footer."""
    if not directory.is_dir():
        return []
    return [p for p in sorted(directory.glob("*.mcap")) if not is_finished(p) and not in_use(p)]
