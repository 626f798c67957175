"""What one run is asked to do: the scenario, its faults, the connection table and the run plan (no FMI call, no file written)."""
