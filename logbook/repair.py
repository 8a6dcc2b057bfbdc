"""Repair a log: copy everything readable into a valid, indexed MCAP file.

A segment cut off by ``kill -9`` has no summary, no chunk index and no footer; most tools
refuse it. :func:`repair` reads it sequentially (logbook.reader), keeps every message of
every complete chunk, with its log time, publish time, sequence, schema and channel, and
writes a new file with the full summary (chunk and message indexes, statistics), then
renames it into place, so the output is either the old file or the whole new one.
Metadata records are copied, and a ``shelfmate.repair`` record says what was done.
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.writer import CompressionType, Writer

from logbook.reader import LogReader

LIBRARY = "shelfmate-logbook-repair"


@dataclass(frozen=True)
class RepairResult:
    sources: list[Path]
    output: Path
    kept: int  # messages copied
    truncated: bool  # the input was cut off or damaged somewhere
    input_finished: bool  # every input segment had its footer
    message_counts: dict[str, int]
    errors: list[str]  # where reading stopped, per damaged segment

    def to_json(self) -> dict[str, Any]:
        return {
            "sources": [str(p) for p in self.sources],
            "output": str(self.output),
            "kept": self.kept,
            "truncated": self.truncated,
            "input_finished": self.input_finished,
            "message_counts": dict(sorted(self.message_counts.items())),
            "errors": self.errors,
        }


def repair(
    source: str | Path | Sequence[str | Path], output: str | Path, *, overwrite: bool = False
) -> RepairResult:
    """Write a valid indexed copy of everything readable in ``source`` to ``output``.

    ``source`` may be one file or a rotated set (merged into one output file).

    Raises:
        FileExistsError: ``output`` exists and ``overwrite`` is False.
        logbook.errors.LogReadError: ``source`` is not an MCAP log.
    """
    out = Path(output)
    reader = LogReader(source)
    if out.exists() and not overwrite and out.resolve() not in [p.resolve() for p in reader.paths]:
        raise FileExistsError(f"{out} exists (pass overwrite=True / --force to replace it)")
    tmp = out.with_name(out.name + ".repairing")
    counts: Counter[str] = Counter()
    schema_ids: dict[tuple[str, str, bytes], int] = {}
    channel_ids: dict[tuple[str, str, int, tuple[tuple[str, str], ...]], int] = {}
    out.parent.mkdir(parents=True, exist_ok=True)
    with tmp.open("wb") as f:
        w = Writer(f, chunk_size=1024 * 1024, compression=CompressionType.NONE)
        w.start(library=LIBRARY)
        for m in reader.raw():
            sid = 0
            if m.schema is not None:
                skey = (m.schema.name, m.schema.encoding, bytes(m.schema.data))
                if skey not in schema_ids:
                    schema_ids[skey] = w.register_schema(*skey)
                sid = schema_ids[skey]
            meta = tuple(sorted(m.channel.metadata.items()))
            ckey = (m.channel.topic, m.channel.message_encoding, sid, meta)
            if ckey not in channel_ids:
                channel_ids[ckey] = w.register_channel(
                    m.channel.topic, m.channel.message_encoding, sid, dict(meta)
                )
            msg = m.message
            w.add_message(
                channel_ids[ckey],
                log_time=msg.log_time,
                data=msg.data,
                publish_time=msg.publish_time,
                sequence=msg.sequence,
            )
            counts[m.topic] += 1
        info = reader.info
        for seg in info.segments:
            for md in seg.metadata:
                w.add_metadata(md.name, dict(md.metadata))
        w.add_metadata(
            "shelfmate.repair",
            {
                "sources": ",".join(str(p) for p in reader.paths),
                "kept": str(sum(counts.values())),
                "truncated": str(info.truncated).lower(),
            },
        )
        w.finish()  # type: ignore[no-untyped-call]
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, out)
    return RepairResult(
        sources=list(reader.paths),
        output=out,
        kept=sum(counts.values()),
        truncated=info.truncated,
        input_finished=all(s.finished for s in info.segments),
        message_counts=dict(counts),
        errors=[f"{s.path.name}: {s.error}" for s in info.segments if s.error],
    )


def repair_in_place(path: Path) -> RepairResult:
    """Repair an unfinished segment where it lies; the original is kept as ``NAME.unfinished``."""
    tmp = path.with_name(path.name + ".fixed")
    result = repair(path, tmp, overwrite=True)
    os.replace(path, path.with_name(path.name + ".unfinished"))
    os.replace(tmp, path)
    return RepairResult(
        sources=result.sources,
        output=path,
        kept=result.kept,
        truncated=result.truncated,
        input_finished=result.input_finished,
        message_counts=result.message_counts,
        errors=result.errors,
    )
