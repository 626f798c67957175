"""The independent reference: the truth-derived columns of the record, computed without the flight software."""
