"""The sweep as a person watches it: trials done / running / pending / failed, the best so
far, and an ETA.

In a terminal it is one live rich progress bar, with a line kept on screen for each failed
trial; when stdout is not a terminal (CI, ``nohup``, a log file) it is one plain line per
trial that ends; ``quiet`` prints nothing.  The ETA weighs each trial that has not finished
by its expected cost (its space's ``Space.cost``: epochs x N frames x the network's measured
per-sample cost for the glove grid, one unit per split for nshot), at the seconds per unit
the finished trials took, spread over the trials running at once.
"""

from __future__ import annotations

import math
import sys
import time

from ray.tune import Callback

from tactile_tune.trials import trial_spec


def duration(seconds: float | None) -> str:
    """``4m05s``, ``1h02m``, ``38s``; ``?`` when unknown."""
    if seconds is None or not math.isfinite(seconds):
        return "?"
    s = int(round(seconds))
    if s >= 3600:
        return f"{s // 3600}h{s % 3600 // 60:02d}m"
    if s >= 60:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s}s"


class Eta:
    """Seconds left, from what finished trials took per unit of expected cost.

    ``costs`` holds the planned trials' costs; a search's trials are not known ahead,
    so of ``total`` those not in ``costs`` count one unit each.  Trials in ``skip``
    (finished before a resume) are taken as ended and never feed the rate.
    """

    def __init__(self, costs: dict[str, float], skip: frozenset = frozenset(), total: int | None = None):
        self.costs = dict(costs)
        self.total = len(costs) if total is None else total
        self.started: dict[str, float] = {}  # key -> when it started (monotonic)
        self.ended: set[str] = set(skip)
        self.spent = self.units = 0.0  # seconds and cost units of finished trials

    def start(self, key: str, now: float) -> None:
        if key not in self.ended:
            self.started.setdefault(key, now)

    def end(self, key: str, now: float, finished: bool) -> None:
        began = self.started.pop(key, None)
        if key in self.ended:
            return
        self.ended.add(key)
        if finished and began is not None:
            self.spent += now - began
            self.units += self.costs.get(key, 1.0)

    def seconds_left(self, now: float, slots: int) -> float | None:
        if self.units <= 0:
            return None  # nothing finished yet: no measured rate
        rate = self.spent / self.units
        pending = sum(c for k, c in self.costs.items() if k not in self.ended and k not in self.started)
        seen_unplanned = len({*self.ended, *self.started} - self.costs.keys())
        pending += max(0, self.total - len(self.costs) - seen_unplanned)  # one unit each
        running = sum(max(0.0, self.costs.get(k, 1.0) * rate - (now - t)) for k, t in self.started.items())
        return (pending * rate + running) / max(1, slots)


class ProgressLine(Callback):
    def __init__(
        self,
        metric: str,
        total: int,
        costs: dict[str, float] | None = None,
        skip: frozenset = frozenset(),
        mode: str = "auto",
        raced: bool = False,
        deadline: float | None = None,
    ):
        """``raced``: the racing searcher picks the trials (``total`` is at most how many run);
        ``deadline``: its budget's end, a ``time.monotonic()`` time, shown in place of the ETA."""
        self.metric, self.total = metric, total
        self.raced, self.deadline = raced, deadline
        self.best = (-math.inf, "")
        self.t0 = time.monotonic()
        self.done: set[str] = set()
        self.failed: set[str] = set()
        self.eta = Eta(costs or {}, skip, total)
        self.slots = 1
        if mode == "auto":
            mode = "live" if sys.stdout.isatty() else "plain"
        self.mode = mode
        self._live = None

    # -- what Ray Tune tells us -------------------------------------------------
    def on_trial_start(self, iteration, trials, trial, **info) -> None:
        self.eta.start(trial_spec(trial)["key"], time.monotonic())
        self.slots = max(self.slots, len(self.eta.started))
        self._refresh(trials)

    def on_trial_result(self, iteration, trials, trial, result, **info) -> None:
        value = result.get(self.metric)
        if isinstance(value, (int, float)) and value > self.best[0]:
            self.best = (float(value), trial_spec(trial)["key"])
        self._refresh(trials)

    def on_trial_complete(self, iteration, trials, trial, **info) -> None:
        self.done.add(trial.trial_id)
        self.eta.end(trial_spec(trial)["key"], time.monotonic(), finished=True)
        self._report(trials, trial, "done")

    def on_trial_error(self, iteration, trials, trial, **info) -> None:
        self.failed.add(trial.trial_id)
        self.eta.end(trial_spec(trial)["key"], time.monotonic(), finished=False)
        self._report(trials, trial, "FAILED")

    def on_experiment_end(self, trials, **info) -> None:
        self.close()

    def close(self) -> None:
        """End the live display (the sweep ended, or was interrupted)."""
        if self._live is not None:
            self._live.stop()
            self._live = None

    def __getstate__(self):  # Ray Tune pickles its callbacks into the experiment state
        state = dict(self.__dict__)
        state["_live"] = None
        return state

    # -- what a person sees -----------------------------------------------------
    def _counts(self, trials) -> tuple[int, int]:
        # Ray updates the status of the trial being reported only after its callbacks.
        ended = self.done | self.failed
        running = sum(t.status == "RUNNING" and t.trial_id not in ended for t in trials)
        return running, max(0, self.total - len(ended) - running)

    def _status(self, trials) -> str:
        running, pending = self._counts(trials)
        best = f" | best {self.metric} {self.best[0]:.3f}" if self.best[1] else ""
        return f"{running} running, {self._pending(pending)}{len(self.failed)} failed{best} | {self._left()}"

    def _pending(self, pending: int) -> str:
        return "" if self.raced else f"{pending} pending, "

    def _left(self) -> str:
        """The ETA; under a budget, the budget's time left instead (the racing fills it)."""
        now = time.monotonic()
        if self.deadline is not None:
            return f"budget left {duration(max(0.0, self.deadline - now))}"
        if self.raced:
            return "racing: ends when every comparison is settled"
        return f"ETA {duration(self.eta.seconds_left(now, self.slots))}"

    def _report(self, trials, trial, what: str) -> None:
        key = trial_spec(trial)["key"]
        if self.mode == "quiet":
            return
        if self.mode == "live":
            self._refresh(trials)
            if what == "FAILED":
                self._live.console.print(f"[red]FAILED[/red] {key}", highlight=False)
            return
        running, pending = self._counts(trials)
        best = f" | best {self.metric} {self.best[0]:.3f} ({self.best[1]})" if self.best[1] else ""
        of = f"{len(self.done)} done" if self.raced else f"{len(self.done)}/{self.total} done"
        print(
            f"[{time.monotonic() - self.t0:6.0f}s] {of}, "
            f"{running} running, {self._pending(pending)}{len(self.failed)} failed"
            f" | {what}: {key}{best} | {self._left()}",
            flush=True,
            file=sys.stdout,
        )

    def _start_live(self) -> None:
        if self._live is None:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            self._live = Progress(
                TextColumn("trials"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                TextColumn("{task.description}"),
                refresh_per_second=2,
            )
            self._task = self._live.add_task("starting", total=self.total)
            self._live.start()

    def _refresh(self, trials) -> None:
        if self.mode != "live":
            return
        self._start_live()
        self._live.update(self._task, completed=len(self.done) + len(self.failed), description=self._status(trials))
