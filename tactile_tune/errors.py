"""The one exception type for bad user input.

Anything raised as :class:`InputError` is shown by the CLI as a single line
(``error: <message>``) with exit code 2 and no traceback.  Raise it at the edge,
where input is validated, with a message that names the bad key or value.
"""


class InputError(Exception):
    """Bad user input: an unknown name, an out-of-range value, a bad file."""


class SweepFailure(Exception):
    """A failure after a sweep started, such as a tracking store that went away.

    The CLI shows it as one line with exit code 1, followed by the resume command:
    what the trials computed is kept in Ray Tune's state, and ``--resume`` records it.
    """


class Interrupted(Exception):
    """Ctrl-C outside Ray Tune's own handling of it, once the sweep's run exists.

    The CLI shows the resume command and exits with 130, as for a Ctrl-C during the trials.
    """

    def __init__(self, name: str):
        super().__init__(name)
        self.name = name
