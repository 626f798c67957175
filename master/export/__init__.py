"""The testbed written out for other tools and readers: SSP, the native replay and the interface document."""
