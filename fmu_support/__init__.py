"""What the three FMU packages share, and nothing of their physics: standard library (and numpy
for the state format).

- :mod:`fmu_support.interface`: the declarative interface of a unit (one :class:`Var` per
  FMU variable: name, type, causality, variability, unit, default, range, description), from
  which the slave's registration, the modelDescription post-processing, the scenario schema,
  the Monte Carlo defaults and clips and docs/interfaces.md are all generated;
- :mod:`fmu_support.state_format`: the data-only format of an FMU state (header, typed value
  tree) and the specs by which each unit declares what its state holds;
- :mod:`fmu_support.slave`: registering an interface on a pythonfmu slave, the guarded
  lifecycle ("never raise through FMI"), the whole-FMU-state mixin and the value tables that
  answer fmi2Get*/fmi2Set*.

The build bundles this package into every FMU beside the unit's own package.
"""
