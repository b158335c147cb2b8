"""A rendered frame that shows itself in a notebook (``_repr_png_``) and saves itself.

``vr.show(image)`` displays a frame in Jupyter (and returns a :class:`Picture` elsewhere, which the
notebook or IPython displays when it is the cell's value); ``Picture.save(path)`` writes it with the
verified writer, like :func:`vrwarp.write_image`.
"""

from __future__ import annotations

import numpy as np

from .errors import InputError


class Picture:
    """A linear RGBA frame ``(H, W, 4)``. ``premultiplied``: RGB premultiplied by alpha (a render over
    black); False: already over a background (then shown opaque)."""

    def __init__(self, image, premultiplied: bool = True):
        a = np.asarray(image)
        if a.ndim != 3 or a.shape[2] != 4:
            raise InputError(f"Picture: expected an (H, W, 4) RGBA array, got shape {a.shape}", field="image")
        self.image, self.premultiplied = a, bool(premultiplied)

    def _repr_png_(self) -> bytes:
        from .io.frames import encode_image

        return encode_image(self.image, "png", premultiplied=self.premultiplied)

    def save(self, path, metadata=None, **options):
        from .io.frames import write_frame

        return write_frame(path, self.image, metadata, premultiplied=self.premultiplied, **options)

    def __array__(self, dtype=None, copy=None):
        return self.image if dtype is None else self.image.astype(dtype)

    def __repr__(self) -> str:
        h, w = self.image.shape[:2]
        return f"<vrwarp.Picture {w}x{h}>"


def show(image, premultiplied: bool = True) -> Picture:
    """Display ``image`` in a Jupyter notebook when there is one; return it as a :class:`Picture`."""
    picture = image if isinstance(image, Picture) else Picture(image, premultiplied)
    try:
        from IPython import get_ipython
        from IPython.display import display
    except ImportError:
        return picture
    if get_ipython() is not None:
        display(picture)
    return picture
