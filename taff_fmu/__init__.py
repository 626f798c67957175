"""TAFF flight core: observer, guidance, control, state machines and safety monitor.

Plain Python with the standard library and numpy only (paper Sec. II); the
FMI adapter is ``taff_fmu.taff_slave``.  Entry point: :class:`taff_fmu.flight.TaffFlightSoftware`.
"""
