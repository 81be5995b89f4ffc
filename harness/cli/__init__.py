"""The console commands of ``[project.scripts]``, each a thin command over a library function:
it reads its command line (:mod:`harness.cli.command_line`), calls the library, prints, and
turns a :class:`~harness.errors.HarnessError` into one line on stderr and exit status 2.

- ``run-campaign`` (:mod:`harness.cli.campaign`);
- ``campaign-report`` (:mod:`harness.cli.report`);
- ``check-regression`` (:mod:`harness.cli.regression`);
- ``deviation-polytope`` (:mod:`harness.cli.polytope`);
- ``paper-fig1`` (:mod:`harness.cli.fig1`);
- ``iso-cube`` (:mod:`harness.cli.iso_cube`);
- ``render-episode`` (:mod:`harness.cli.render`);
- ``validate-recording``, ``calibrate-plant``, ``make-recording`` (:mod:`harness.cli.recording`).
"""
