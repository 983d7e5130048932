"""Errors that reach the user as one line and exit code 2."""


class UserInputError(Exception):
    """A problem with something the user handed us (a file, an option, a config key).

    The message must already name the file or option and the reason, e.g.
    ``"networks/left_turn.net.xml: line 3: lane 'e1_0' has no shape"``.
    The CLI prints it on one line to stderr and exits with code 2.
    """


class WorkerFailed(RuntimeError):
    """A worker process died (killed, out of memory, a crash in SUMO). The CLI prints it on one
    line and exits with code 1."""
