"""Experiment kinds behind one interface (:class:`~harness.kinds.base.ExperimentKind`), listed
in :mod:`harness.kinds.registry`: the layer between the commands (:mod:`harness.cli`) and
everything they run, so that the commands dispatch through the registry only."""
