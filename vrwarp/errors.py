"""One exception family for everything vrwarp refuses or fails to do.

Every message names what is wrong and where (argument, file, prim, attribute),
so the CLI can print it as one line and exit 2.
"""

from contextlib import contextmanager


class VrwarpError(Exception):
    """Base of all vrwarp errors."""


class InputError(VrwarpError, ValueError):
    """Bad input: an argument, an array, a transfer function, a camera.

    ``field`` is the argument path the message is about (``"TransferFunction.opacities"``,
    ``"Camera.focal_length"``, ``"Scene.lights[2].radius"``), or None. Readers of other formats
    (the USD reader) look it up to name their own attribute instead of parsing the message.
    """

    def __init__(self, message: str = "", field: str | None = None):
        super().__init__(message)
        self.field = field

    def __reduce__(self):
        # Exception pickles as type(*args), which would drop .field (Dask ships these to the client)
        return type(self), (str(self), self.field), self.__dict__


class SceneFileError(InputError):
    """A scene or data file that is missing, unreadable or malformed."""


class RenderError(VrwarpError, RuntimeError):
    """The render itself failed (not the user's input)."""


class EmptyFrameWarning(UserWarning):
    """A frame came out empty: nothing of the volume in view, or nothing opaque in it."""


class SaturatedFrameWarning(UserWarning):
    """Most of a frame's covered pixels reach 1.0 (the lights' E or the exposure is too high)."""


class PaperClampWarning(UserWarning):
    """'paper' compositing would have made a transmittance grow; it was clamped (rendering model §6)."""


class BlendLightsWarning(UserWarning):
    """A blend mode (mip, minip, average) renders unshaded: the scene's lights are not used (rendering model §13)."""


@contextmanager
def frame_failure(frame, keep_cause: bool = True):
    """Inside: a VrwarpError passes through; any other exception becomes a RenderError naming the frame.

    ``keep_cause=False`` drops the original exception (frames on a Dask farm: the client gets the
    message, not a traceback that may not pickle).
    """
    try:
        yield
    except VrwarpError:
        raise
    except Exception as exc:  # noqa: BLE001 - reported with the frame number
        raise RenderError(f"frame {frame}: {type(exc).__name__}: {exc}") from (exc if keep_cause else None)
