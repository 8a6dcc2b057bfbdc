"""logbook: the MCAP shift log — recorder, tick recorder, reader, repair, review.

May import hal and sim (never bt, skills, plan, interaction, perception, station).

- :mod:`logbook.recorder` — ``Recorder`` / ``RecorderConfig``: JSON topics with JSON
  schemas, Foxglove images and scenes, timer flush, rotation, repair on start;
- :mod:`logbook.ticks` — ``TickRecorder``: a py_trees post-tick handler (/bt/tree,
  /bt/tick, /bt/blackboard);
- :mod:`logbook.topics` — topic names, payload types, JSON schemas, ``check_payload``;
- :mod:`logbook.reader` — ``LogReader``, ``read_log``, ``log_info`` for finished,
  truncated and rotated logs; :mod:`logbook.repair` — ``repair``;
- :mod:`logbook.review` — ``review``; :mod:`logbook.report` — ``write_html``;
- :mod:`logbook.bench`, :mod:`logbook.soak` — the benchmarks and the process they kill.

Errors: :mod:`logbook.errors`. See docs/logbook.md. The replay backend comes later.
"""
