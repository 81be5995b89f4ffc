"""Scenarios: what a scenario file describes, read with every key checked.

The frozen dataclasses of each kind (:mod:`~harness.scenario.model` for one arm,
:mod:`~harness.scenario.two_arms`, :mod:`~harness.scenario.arms`), the plant's parameters
(:mod:`~harness.scenario.plant`) and a sweep's points (:mod:`~harness.scenario.sweep`); their
parsers (:mod:`~harness.scenario.single_arm`, :mod:`~harness.scenario.two_arms_parser`,
:mod:`~harness.scenario.arms_parser`) on one declarative validator
(:mod:`~harness.scenario.validator`); the loader (:mod:`~harness.scenario.loader`) and the
kinds' names (:mod:`~harness.scenario.names`). Nothing here imports the campaigns, the
analysis, the commands, the kinds, the recordings, the rendering, the predictions or the
simulation (the layers' contract, ``pyproject.toml``).
"""
