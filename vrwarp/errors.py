"""One exception family for everything vrwarp refuses or fails to do.

Every message names what is wrong and where (argument, file, prim, attribute),
so the CLI can print it as one line and exit 2.
"""


class VrwarpError(Exception):
    """Base of all vrwarp errors."""


class InputError(VrwarpError, ValueError):
    """Bad input: an argument, an array, a transfer function, a camera."""


class SceneFileError(InputError):
    """A scene or data file that is missing, unreadable or malformed."""


class RenderError(VrwarpError, RuntimeError):
    """The render itself failed (not the user's input)."""
