"""kill -9 mid-shift: the file reads without its footer, loses <= 250 ms, and repairs."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from mcap.reader import NonSeekingReader, make_reader

from logbook import files, topics
from logbook.bench import soak_command
from logbook.recorder import Recorder, RecorderConfig

LOSS_MS = 250.0


def _ticks_in(path: Path) -> list[tuple[int, float]]:
    """(tick, t_s) readable from an unfinished file, the way any mcap user would read it."""
    out = []
    with path.open("rb") as f:
        try:
            for _, channel, message in NonSeekingReader(f).iter_messages(log_time_order=False):
                if channel.topic == topics.TICK:
                    out.append((json.loads(message.data)["tick"], message.log_time / 1e9))
        except Exception:  # noqa: BLE001 - the truncation error ends the readable part
            pass
    return out


def _poll(predicate: object, timeout_s: float, what: str) -> None:
    assert callable(predicate)
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} not within {timeout_s} s")
        time.sleep(0.01)


def test_sigkill_mid_shift_loses_at_most_250_ms_and_repairs_to_an_indexed_file(
    tmp_path: Path,
) -> None:
    log_dir = tmp_path / "logs"
    proc = subprocess.Popen(soak_command(log_dir), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        _poll(lambda: list(log_dir.glob("*.mcap")), 60.0, "the soak process's segment")
        (segment,) = log_dir.glob("*.mcap")
        _poll(lambda: len(_ticks_in(segment)) >= 60, 30.0, "60 ticks in the file")
        killed_at = time.time()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
        assert proc.stdout is not None
        assert proc.stderr is not None
        proc.stdout.close()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    assert not files.is_finished(segment)

    ticks = _ticks_in(segment)
    numbers = [n for n, _ in ticks]
    assert numbers == list(range(1, len(numbers) + 1))  # no gap
    lost_ms = (killed_at - max(t for _, t in ticks)) * 1e3
    assert lost_ms <= LOSS_MS

    fixed = tmp_path / "fixed.mcap"
    r = subprocess.run(
        [sys.executable, "-m", "station.cli", "logs", "repair", str(segment), str(fixed), "--json"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    result = json.loads(r.stdout)
    assert result["truncated"] is True
    assert result["message_counts"][topics.TICK] == len(ticks)
    with fixed.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        assert summary.statistics is not None
        assert summary.chunk_indexes
        kept = sum(1 for _ in reader.iter_messages())
    assert kept == summary.statistics.message_count == result["kept"]

    # The next shift in that directory repairs the segment it finds unfinished.
    with Recorder(RecorderConfig(path=log_dir)) as rec:
        assert [p.output for p in rec.repaired] == [segment]
    assert files.is_finished(segment)
