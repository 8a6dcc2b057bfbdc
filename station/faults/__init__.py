"""Fault-injection campaigns on the simulated cell: the fault library, one faulted run's
measurement, and campaigns over classes x scenarios x seeds (docs/faults.md)."""
