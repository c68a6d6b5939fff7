"""``python -m tests.e2e.stop_in_record run ...``: the CLI, with its driver killed (SIGKILL)
inside the first trial's record step, right after the artifact hook logged the model and
before the writer tagged the run and ended it: a stop that once left every later --resume failing.

The hook itself runs unchanged; only the kill is added after it. Used by test_resume.py."""

import os
import signal

from tactile_tune.tracking import glove_artifacts

_logged = glove_artifacts.GloveArtifacts.__call__


def _then_killed(self, *args, **kwargs):
    _logged(self, *args, **kwargs)
    os.kill(os.getpid(), signal.SIGKILL)


if __name__ == "__main__":
    from tactile_tune.cli import entry

    glove_artifacts.GloveArtifacts.__call__ = _then_killed
    entry()
