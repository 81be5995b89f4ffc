"""Recordings of a real robot: force steps read from Parquet/CSV tables or ROS bags, found by
segmentation, measured the paper's way, predicted, replayed in simulation and used to calibrate
the plant's friction (see ``docs/recordings.md``).

Modules, in the order the data flows: :mod:`~harness.recording.schema` (the streams and the
samples tables' columns), :mod:`~harness.recording.config` (the recording TOML),
:mod:`~harness.recording.tables` and :mod:`~harness.recording.bags` (reading them; the
bags' messages decoded by :mod:`~harness.recording.wire`),
:mod:`~harness.recording.alignment` (onto the joint states' clock),
:mod:`~harness.recording.segmentation` (the steps), :mod:`~harness.recording.measurement`
(their deviations), :mod:`~harness.recording.grouping` (into Table I's configurations, axes
and forces), :mod:`~harness.recording.kind` (the experiment kind: predictions, files,
summary, report, regression figures), :mod:`~harness.recording.twin` (the simulation twin),
:mod:`~harness.recording.calibration` (the plant's friction fitted),
:mod:`~harness.recording.generator` (test recordings, written by
:mod:`~harness.recording.writers`), :mod:`~harness.recording.report` and
:mod:`~harness.cli.recording`.
"""
