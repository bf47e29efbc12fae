"""Errors for bad input: each names the input and says how to fix it."""


class MjxfootError(Exception):
    """Base class of the errors mjxfoot raises for bad input."""


class ModelNotFoundError(MjxfootError, FileNotFoundError):
    """The MS-Human-700 model could not be located."""


class ModelFormatError(MjxfootError, ValueError):
    """An MJCF file or mesh is malformed or has the wrong structure."""


class UnsupportedFeatureError(MjxfootError, NotImplementedError):
    """A model feature the MJX JAX backend would not simulate faithfully."""
