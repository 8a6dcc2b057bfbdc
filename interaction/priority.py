"""CPU priority of the interaction layer's background work (LLM, TTS, STT).

Speech and the LLM are background work: on a two-core station PC they must not
delay the tree's ticks or the kiosk's STOP. Their threads and worker processes run
at nice :data:`BACKGROUND_NICE` (Linux keeps a nice value per thread, so lowering
one worker thread leaves the rest of its process alone). Lowering a priority needs
no privilege; nothing here raises one.
"""

from __future__ import annotations

import os
import threading

#: The nice value of LLM, TTS and STT workers (0 is normal, 19 the lowest).
BACKGROUND_NICE = 10


def lower_this_thread(nice: int = BACKGROUND_NICE) -> None:
    """Run the calling thread (and the threads it starts later) at ``nice``.

    A no-op where the OS has no per-thread priorities or refuses (never an error:
    a worker at normal priority still works).
    """
    if not hasattr(os, "setpriority"):
        return
    tid = threading.get_native_id()
    try:
        current = os.getpriority(os.PRIO_PROCESS, tid)
        if current < nice:
            os.setpriority(os.PRIO_PROCESS, tid, nice)
    except OSError:
        return
