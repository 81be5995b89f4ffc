"""The harness's exceptions: one family, each message naming what was wrong and what is allowed."""

from __future__ import annotations


class HarnessError(Exception):
    """Base class of every error the harness reports to its user without a traceback."""


class ScenarioError(HarnessError):
    """A scenario file that cannot be read, or whose content is invalid.

    The message names the file, the key and what is allowed.
    """

    def __init__(self, path: object, key: str | None, problem: str) -> None:
        where = f"{path}" if key is None else f"{path}: key '{key}'"
        super().__init__(f"{where}: {problem}")
        self.path = path
        self.key = key
        self.problem = problem


class OutputError(HarnessError):
    """An output directory that cannot be written, or holds another campaign."""


class RobotModelError(HarnessError):
    """The robot description cannot be found or loaded.

    Attributes:
        key: the ``[robot]`` scenario key the problem belongs to (``model``, ``urdf``,
            ``tcp_frame``, ``locked_joints``...), or None.
    """

    def __init__(self, message: str, key: str | None = None) -> None:
        super().__init__(message)
        self.key = key


class CommandLineError(HarnessError):
    """A command-line value a command cannot use; the message names the option."""


class RegressionInputError(HarnessError):
    """A regression check that cannot be made: a missing or unreadable campaign or baseline file,
    or a baseline recorded for another scenario. The message names the file."""


class CampaignInterruptedError(HarnessError):
    """The user stopped a campaign (Ctrl-C); the shards finished so far are kept."""

    def __init__(self, done: int, total: int, out_dir: object) -> None:
        super().__init__(
            f"interrupted: {done} of {total} shards are finished and kept in {out_dir}; "
            "run the same command again to resume"
        )
        self.done = done
        self.total = total


class ControllerClassError(HarnessError):
    """A controller that cannot be found or used: an unknown registered name, a module that
    does not import, a missing attribute, or not a :class:`controllers.Controller` subclass."""


class RecordingError(HarnessError):
    """A robot recording that cannot be used: a missing topic or column, unsorted or duplicated
    timestamps, NaN samples, joint names that are not the robot's, a wrench in an unknown frame,
    no force step, a gap longer than the plateau. The message names the file and the topic or
    column; the recording itself is never modified."""


class DatasetSchemaError(HarnessError):
    """A campaign's Parquet file whose columns do not match its declared schema
    (:mod:`harness.campaign.schemas`): a column missing or of another type. The message names
    the file and the column."""
