"""Making and inspecting FMU files: the build, the modelDescription, validation and the native loader (no simulation)."""
