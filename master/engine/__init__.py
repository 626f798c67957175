"""Running a plan through FMI: the units, the step, the run-time hooks on the wires and the checkpoints."""
