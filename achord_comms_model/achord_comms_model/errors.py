"""The specific errors of the comms model, so callers can count or report each kind."""


class CommsModelError(ValueError):
    """Base class: an input the comms model cannot use."""


class InvalidPositionError(CommsModelError):
    """A position has a NaN or infinite coordinate, or the wrong shape."""


class InvalidDistanceError(CommsModelError):
    """A distance is negative, NaN or infinite."""


class InvalidSampleError(CommsModelError):
    """Samples for a fit are too few, malformed, or cannot determine both parameters."""


class UnknownNodeError(CommsModelError):
    """A node id is not in the mesh or IRM."""


class MissingOriginError(CommsModelError):
    """A received IRM record has no origin (the robot id that orders last-writer-wins)."""


class UnknownNodeTypeError(CommsModelError):
    """A node type (mesh kind or IRM type) is not one the model knows."""


class LinkSourceError(CommsModelError):
    """A link-quality source is misconfigured."""
