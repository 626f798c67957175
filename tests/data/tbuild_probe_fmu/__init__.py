"""A tiny FMU unit used only by tests/test_build.py to exercise master/fmutools/build.py.

Its name is deliberately unlike any project package, so that importing it in a
build subprocess can never shadow (or be shadowed by) a real unit.
"""
