"""Every file format of FORMATS.md, image folders and videos, atomic writes.

This is the only layer of the core package that touches paths; everything it
reads is checked here and reported as a :class:`hiatrack.HiatrackError`
naming the file, table, key or camera.
"""
