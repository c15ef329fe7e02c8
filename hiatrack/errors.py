"""The project's error type for bad user input.

A :class:`HiatrackError` carries a one-line message that names the culprit
(file, camera, frame, key). The command-line front end prints it as
``error: <message>`` and exits with status 2; with ``--verbose`` it also
prints the traceback. Anything else that escapes is a bug in hiatrack.

Expected numerical failures (a degenerate estimate, a diverging filter, a
lost track) are *not* errors: functions report them as a status in their
result.
"""


class HiatrackError(Exception):
    """Bad input from the user: a missing file, a malformed key, an unusable
    camera. The message is one line and names what is wrong."""

    exit_code = 2
