"""Files in and out: frames (OpenImageIO, only in ``io.frames``), movies (PyAV) and the data readers.

Importing ``vrwarp.io`` loads no I/O library; each module imports its own on first use.
"""
