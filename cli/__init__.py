"""The ``hiatrack`` command line: thin click commands over :mod:`hiatrack`."""
