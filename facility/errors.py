"""The exceptions the facility raises. The CLI turns each into one line and an exit code."""


class FacilityError(Exception):
    """Root of every error this project raises on purpose."""

    exit_code = 1


class ScenarioError(FacilityError):
    """A scenario file or override is invalid (file, line, field in the message)."""

    exit_code = 2


class ModelError(FacilityError):
    """A model could not be built (bad MJCF, impossible inertia, ...)."""

    exit_code = 2


class RunDirError(FacilityError):
    """A run folder is missing, has no readable trace, or cannot be used as asked."""

    exit_code = 2


class SafetyStop(FacilityError):
    """A run stopped because a limit would be (or was) violated."""

    exit_code = 3
