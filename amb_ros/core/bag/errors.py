"""The one error type of the bag tools (no import of any bag library)."""


class BagError(ValueError):
    """A bag that cannot be read, with a one-line reason."""
