"""The TAFF flight software on its own computer: the target of the hardware-in-the-loop link (docs/hil.md)."""
