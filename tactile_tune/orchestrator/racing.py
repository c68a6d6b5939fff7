"""Racing: a Ray Tune ``Searcher`` that spends a grid's repeats where a verdict is still open.

``--repeats auto`` runs a glove grid with it (``orchestrator/sweep.py``; ``docs/reports.md``, "Racing").

It is given the grid's trials at the most repeats any value may get (the plan built with
``repeats = n_max``: every key, seed and alias as ``glove_grid`` makes them) and chooses which of
them run:

- **First pass.**  Every value of every study gets ``n_min`` (3) repeats, studies in the order
  of the papers' headline findings (``HEADLINE``: more frames help, the lr optimum, cluster
  frames; ``tools/seed_agreement.py`` names the same three), then the other studies in the order
  ``findings.claims`` lists them, then any study without a claim.  Within a study it goes repeat
  by repeat, the longest trial first, so that a study cut short by the budget still has whole
  pairs.  A trial that two studies share (``glove_grid._shared``) runs once, for the first.
  With ``headline_first``, the headline studies' open comparisons are raced as soon as their
  first pass is done, before the other studies' first pass: a budget that cannot hold both
  cuts the other studies ("not run: budget"), not the repeats of the findings the grid is run
  for.  The other studies' first pass fills the slots while no headline repeat can start.
- **Racing.**  Each study's family of comparisons is ``findings.claims``'s, judged on the same
  metrics as the report.  After every change it recomputes, with ``reports.sequential``, which
  comparisons are still open: resolved (group-sequential test, Holm over the family), futile
  (under a 10% chance of resolving within ``n_max``, given its repeats so far, at the paper's
  difference where it gives one, else the observed one: ``sequential.futile``), at ``n_max``
  repeats, or without results (its first pass failed or diverged).
  The next trial is the next repeat of an open comparison of the headline studies while one
  of them is open and fits the budget (``headline_first``: the findings users run the grid
  for get the repeats first), else of any open comparison; among them, the one with the highest
  ``sequential.lookahead_value``: its best chance of resolving at a look to come, per second
  of the repeats it takes to get there, a repeat costing what its trials still cost.  A repeat
  of a comparison is repeat r of both its cells (the same seed, so the pair), so the cost counts
  only the cells that lack r; repeats already running count
  as if done (their cells' diff and spread as observed), so the slots stay busy.
- **Budget.**  ``deadline`` is a ``clock()`` time (monotonic seconds).  A trial is suggested
  only if ``clock() + cost_s(config)`` is within it; the first pass runs in order, so its first
  trial that does not fit ends the run, while racing takes the best repeat that fits.  It
  returns ``Searcher.FINISHED`` once nothing fits or nothing is open, ``None`` while it must
  wait for results.  Ray's ``SearchGenerator`` never asks again after ``FINISHED``.

Every decision is a function of which trials are done (with their values), running or failed,
never of the order they finished in: the looks are a comparison's repeats in repeat order
(``sequential.look_pvalues``), so a resumed run that reads the record (``rebuild``) makes the
same decisions.  ``get_state``/``save`` hold only JSON: the results by key, the running trials
by Ray trial id, and whether it has finished.  ``stops()`` says for each comparison how many
repeats it had and why it stopped: resolved, futile, max repeats, budget (or not run: budget),
no result.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass

import numpy as np
from ray.tune.search import Searcher

from tactile_tune.reports import sequential
from tactile_tune.reports.findings import NOT_RUN, claims  # NOT_RUN: the budget ended before its first pass
from tactile_tune.reports.stats import t_tests
from tactile_tune.search_spaces.base import TrialSpec

N_MIN, N_MAX = sequential.N_MIN, sequential.N_MAX
HEADLINE = ("nframes", "lr", "cluster")  # raced first: the papers' headline findings
TOP1, CLUSTER_TOP1 = "test_top1", "test_cluster_top1"  # what the findings judge
STATE_FORMAT = 1

# Why a comparison is no longer raced (``Stop.reason``).
OPEN = "open"  # still being raced
RESOLVED = "resolved"
FUTILE = "futile"
MAX_REPEATS = "max repeats"
NO_RESULT = "no result"  # its first pass left fewer than n_min usable pairs (failed or diverged trials)
BUDGET = "budget"  # open when the budget ran out


@dataclass(frozen=True)
class Side:
    """One side of a comparison: ``metric`` of ``cell``'s trials, read at ``epoch``."""

    cell: str  # "study:value" of the trial that computes it (the first study of a shared trial)
    metric: str
    epoch: int


@dataclass(frozen=True)
class Comparison:
    study: str
    comparison: str  # findings' label, e.g. "lr 0.001 vs lr 1e-06"
    a: Side
    b: Side
    paper_diff: float | None


@dataclass(frozen=True)
class Stop:
    """A comparison's state, for the report: the repeats its looks used and why it stopped."""

    study: str
    comparison: str
    repeats: int
    reason: str
    paired: bool
    diff: float  # observed a - b over those repeats; NaN before the first look
    sd: float


@dataclass
class _Status:
    """What one comparison's data say now (``Racing.analyse``)."""

    comp: Comparison
    pairs: list[tuple[float, float]]  # the look's pairs, repeats in order
    projected: int  # usable repeats once the running ones end
    next_repeat: int | None  # the repeat a new trial of it would be; None: every repeat is taken
    running: bool
    reason: str = OPEN
    diff: float = math.nan
    sd: float = math.nan
    open_in_family: int = 1


class RacingSearcher(Searcher):
    """The racing scheduler as a Ray Tune ``Searcher`` (module docstring).  Use it under a
    ``ConcurrencyLimiter`` with the sweep's slots; ``suggest`` returns ``{"trial": config}``,
    the grid's own config with its ``key`` and ``run_name``, as the grid's ``param_space`` has.

    ``trials``: the grid at ``n_max`` repeats.  ``cost_s(config)``: a trial's expected seconds
    (the ETA's cost model: seconds per unit times the space's ``Space.cost``).  A rate common
    to all trials changes only what fits the budget, not which repeat is worth the most, so a
    resumed run with a newly measured rate still makes the same choices.  ``deadline``:
    ``clock()`` seconds; None for no budget.  ``references``: a user study's reference value,
    as ``findings.claims`` takes it.  ``value``: what a repeat is worth, with
    ``sequential.lookahead_value``'s arguments (the default; ``sequential.repeat_value``, which
    sees only the next look, or another rule can be given in its place)."""

    def __init__(
        self,
        trials: Iterable[TrialSpec],
        cost_s: Callable[[dict], float],
        deadline: float | None = None,
        clock: Callable[[], float] = time.monotonic,
        references: dict[str, str] | None = None,
        n_min: int = N_MIN,
        n_max: int = N_MAX,
        metric: str | None = "val_top1",
        mode: str | None = "max",
        value: Callable = sequential.lookahead_value,
        headline_first: bool = True,
    ):
        super().__init__(metric=metric, mode=mode)
        self.racing = Racing(trials, references, n_min, n_max, value, headline_first, cost_s)
        self.cost_s, self.deadline, self.clock = cost_s, deadline, clock
        self.running: dict[str, str] = {}  # Ray trial id -> key
        self.partial: dict[str, dict[str, dict[str, float]]] = {}  # trial id -> values read so far
        self.results: dict[str, dict[str, dict[str, float]]] = {}  # key -> epoch -> metric -> value; {} failed
        self.diverged: list[str] = []  # running trial ids that reported a non-finite loss
        self.finished: str | None = None  # "budget" or "done" once FINISHED was returned
        # A resume of a race that had ended: it suggests nothing, and its record stays as it was.
        self.ended_before: str | None = None
        # key -> the budget's seconds left when this command chose the trial: Ray may start it
        # later (a worker's cold start), so this, not the run's start time, shows the budget kept.
        self.chosen_left_s: dict[str, float] = {}

    # -- Ray Tune's interface ------------------------------------------------------------------
    def set_search_properties(self, metric, mode, config, **spec) -> bool:
        """The grid needs no search space: accept Tune's metric and mode where none were given."""
        self._metric = self._metric or metric
        self._mode = self._mode or mode
        return True

    def suggest(self, trial_id: str):
        if self.finished:
            return Searcher.FINISHED
        spec, why = self.racing.next_trial(self.results, set(self.running.values()), self._fits, self.cost_s)
        if spec is None:
            if why is None:
                return None  # nothing to start until a running trial ends
            self.finished = why
            return Searcher.FINISHED
        self.running[trial_id] = spec.key
        if self.deadline is not None:
            self.chosen_left_s[spec.key] = round(self.deadline - self.clock(), 1)
        return {"trial": spec.wire()}

    def on_trial_result(self, trial_id: str, result: dict) -> None:
        key = self.running.get(trial_id)
        if key is not None:
            self._read(trial_id, key, result)

    def on_trial_complete(self, trial_id: str, result: dict | None = None, error: bool = False) -> None:
        key = self.running.pop(trial_id, None)
        if key is None:
            return  # not one of ours (or already recorded)
        if result and not error:
            self._read(trial_id, key, result)
            observe = getattr(self.cost_s, "observe", None)  # a cost model that learns the rate
            if observe is not None:
                observe(self.racing.by_key[key].config, result.get("time_total_s"))
        values = self.partial.pop(trial_id, {})
        diverged = trial_id in self.diverged
        self.diverged = [t for t in self.diverged if t != trial_id]
        # As the report (reports/record.usable): a crashed or diverged trial has no result.
        self.results[key] = {} if error or diverged else values

    def get_state(self) -> dict:
        """A JSON copy: the results by key, the running trials by Ray trial id and what they
        reported so far, and whether FINISHED was returned.  The trials, cost model and deadline
        are the constructor's, not state."""
        state = {
            "format": STATE_FORMAT,
            "results": self.results,
            "running": self.running,
            "partial": self.partial,
            "diverged": self.diverged,
            "finished": self.finished,
        }
        return json.loads(json.dumps(state))

    def set_state(self, state: dict) -> None:
        if state.get("format") != STATE_FORMAT:
            raise ValueError(f"racing state format {state.get('format')!r}; this version reads {STATE_FORMAT}")
        self.results = {k: dict(v) for k, v in state["results"].items()}
        self.running = dict(state["running"])
        self.partial = {k: dict(v) for k, v in state["partial"].items()}
        self.diverged = list(state["diverged"])
        self.finished = state["finished"]

    def save(self, checkpoint_path: str) -> None:
        """JSON, though Ray names the file ``searcher-state-*.pkl``."""
        with open(checkpoint_path, "w") as f:
            json.dump(self.get_state(), f)

    def restore(self, checkpoint_path: str) -> None:
        with open(checkpoint_path) as f:
            self.set_state(json.load(f))

    # -- for the report ------------------------------------------------------------------------
    def stops(self) -> list[Stop]:
        """Every comparison, in racing order: its repeats so far and why it is not raced (OPEN if it is)."""
        out = []
        for st in self.racing.analyse(self.results, set(self.running.values())):
            reason = st.reason
            if reason == OPEN and self.finished == "budget":
                reason = BUDGET if len(st.pairs) >= self.racing.n_min else NOT_RUN
            fam = self.racing.paired[st.comp.study]
            out.append(Stop(st.comp.study, st.comp.comparison, len(st.pairs), reason, fam, st.diff, st.sd))
        return out

    def stops_json(self) -> list[dict]:
        return [asdict(s) for s in self.stops()]

    def first_pass_s(self) -> float:
        """The seconds of the first pass's trials that have not run, by ``cost_s``: with the
        slots, what the run can say up front about whether the first pass fits the budget."""
        taken = self.results.keys() | set(self.running.values())
        return sum(self.cost_s(t.config) for t in self.racing.first_pass if t.key not in taken)

    # -- inside --------------------------------------------------------------------------------
    def _fits(self, config: dict) -> bool:
        return self.deadline is None or self.clock() + self.cost_s(config) <= self.deadline

    def _read(self, trial_id: str, key: str, result: dict) -> None:
        """Keep the values the comparisons read: the judged metrics at the epochs the trial is read at."""
        values = self.partial.setdefault(trial_id, {})
        if result.get("diverged") and trial_id not in self.diverged:
            self.diverged.append(trial_id)
        epoch = result.get("epoch")
        wanted = self.racing.reads.get(key, {})
        if epoch is None or str(epoch) not in wanted:
            return
        got = {m: float(result[m]) for m in wanted[str(epoch)] if _finite(result.get(m))}
        values.setdefault(str(epoch), {}).update(got)


def rebuild(trials: Iterable[TrialSpec], records: Iterable[tuple[dict, dict | None]], **kwargs) -> RacingSearcher:
    """The searcher a resumed run starts from, built from the record alone: ``records`` are
    (trial config, values) of the trials that ended, values ``{epoch: {metric: value}}`` as
    MLflow has them (the metric's history at the epochs the trial is read at), None or ``{}``
    for a trial that failed or diverged.  Nothing is running.  ``kwargs``: ``RacingSearcher``'s."""
    searcher = RacingSearcher(trials, **kwargs)
    for config, values in records:
        key = config["key"]
        if key not in searcher.racing.by_key:
            raise ValueError(f"trial {key} is not in this racing grid")
        clean = {
            str(e): {m: float(v) for m, v in row.items() if _finite(v)} for e, row in (values or {}).items() if row
        }
        searcher.results[key] = clean
    return searcher


class Racing:
    """The decisions, as pure functions of (results by key, running keys): no Ray in here."""

    def __init__(
        self,
        trials: Iterable[TrialSpec],
        references: dict[str, str] | None = None,
        n_min: int = N_MIN,
        n_max: int = N_MAX,
        value: Callable = sequential.lookahead_value,
        headline_first: bool = True,
        cost: Callable[[dict], float] = lambda config: 1.0,
    ):
        if not 2 <= n_min <= n_max:
            raise ValueError(f"need 2 <= n_min <= n_max, got {n_min} and {n_max}")
        self.n_min, self.n_max, self.value = n_min, n_max, value
        self.headline_first = headline_first
        self.cost = cost  # a trial's expected cost: a round of the first pass runs the dearest first
        self.cells: dict[str, dict[int, TrialSpec]] = {}  # cell -> repeat -> trial
        self.by_key: dict[str, TrialSpec] = {}
        members: dict[tuple[str, str], tuple[str, int]] = {}  # (study, value) -> (cell, epoch read)
        study_order: list[str] = []
        for t in trials:
            cfg = t.config
            cell = f"{cfg['study']}:{cfg['value']}"
            self.cells.setdefault(cell, {})[t.repeat] = t
            self.by_key[t.key] = t
            read_at = list(t.read_at) or [cfg["epochs"]]
            own = [(("epochs", str(e)), e) for e in read_at] if cfg["study"] == "epochs" else []
            own = own or [((cfg["study"], cfg["value"]), read_at[-1])]
            # A shared trial counts in each study it stands for, read at its last epoch (glove_tables.collect).
            aliases = [(tuple(a.split(":", 1)), read_at[-1]) for a in cfg.get("aliases", [])]
            for member, epoch in own + aliases:
                members.setdefault(member, (cell, epoch))
                if member[0] not in study_order:
                    study_order.append(member[0])
        finals = {}
        for study, value in members:
            finals.setdefault(study, {})[value] = {}
        families = claims(finals, references or {})
        order = [s for s in HEADLINE if s in families] + [s for s in families if s not in HEADLINE]
        self.families: dict[str, list[Comparison]] = {}
        for study in order:
            self.families[study] = [self._comparison(c, members) for c in families[study]]
        self.study_order = order + [s for s in study_order if s not in order]
        # Pairs by seed where repeat r of both cells trains with one seed (every glove grid does), as findings.
        self.paired = {s: all(self._seeds_match(c) for c in fam) for s, fam in self.families.items()}
        self.first_pass = self._first_pass(members)
        # key -> epoch -> the metrics some comparison reads there
        self.reads: dict[str, dict[str, set[str]]] = {}
        for fam in self.families.values():
            for c in fam:
                for side in (c.a, c.b):
                    for t in self.cells[side.cell].values():
                        self.reads.setdefault(t.key, {}).setdefault(str(side.epoch), set()).add(side.metric)

    def _comparison(self, claim, members) -> Comparison:
        if claim.study == "cluster":  # cluster against random frames: two metrics of one trial
            cell, epoch = members[("nframes", claim.a)]
            return Comparison(
                claim.study, claim.comparison, Side(cell, CLUSTER_TOP1, epoch), Side(cell, TOP1, epoch), None
            )
        (ca, ea), (cb, eb) = members[(claim.study, claim.a)], members[(claim.study, claim.b)]
        return Comparison(
            claim.study, claim.comparison, Side(ca, TOP1, ea), Side(cb, claim.metric_b, eb), claim.paper_diff
        )

    def _seeds_match(self, c: Comparison) -> bool:
        ra, rb = self.cells[c.a.cell], self.cells[c.b.cell]
        return all(ra[r].config.get("seed") == rb[r].config.get("seed") for r in ra.keys() & rb.keys())

    def _first_pass(self, members) -> list[TrialSpec]:
        """Every cell's first n_min repeats, study by study in racing order, repeat by repeat,
        the longest first (a shared cell goes with the first study that has it)."""
        by_study: dict[str, list[str]] = {}
        for (study, _), (cell, _) in members.items():
            if cell not in by_study.setdefault(study, []):
                by_study[study].append(cell)
        out, seen = [], set()
        self.headline_trials = 0  # the first pass's leading trials that are the headline studies'
        for study in self.study_order:
            cells = [c for c in by_study.get(study, []) if c not in seen]
            seen.update(cells)
            for r in range(self.n_min):
                row = [self.cells[c][r] for c in cells if r in self.cells[c]]
                out += sorted(row, key=lambda t: (-self.cost(t.config), t.key))
            if study in HEADLINE and study in self.families:  # those come first in study_order
                self.headline_trials = len(out)
        return out

    # -- the decisions ---------------------------------------------------------------------------
    def next_trial(
        self, results: dict, running: set[str], fits: Callable[[dict], bool], cost_s: Callable[[dict], float]
    ) -> tuple[TrialSpec | None, str | None]:
        """(the trial to start, None) or (None, why not): None to wait for running trials,
        "budget" when the next trial does not fit, "done" when nothing is open.  ``fits(config)``:
        whether a trial started now ends within the budget; ``cost_s(config)``: its seconds."""
        taken = results.keys() | running
        head = self.headline_trials if self.headline_first else len(self.first_pass)
        # The headline studies' first pass, their racing, the other studies' first pass, then
        # racing of every open comparison (the headline ones first while one is open and fits).
        for t in self.first_pass[:head]:
            if t.key not in taken:
                return (t, None) if fits(t.config) else (None, "budget")
        statuses = self.analyse(results, running)
        blocked = False
        if self.headline_first:
            best, blocked = self._race(statuses, taken, fits, cost_s, HEADLINE)
            if best is not None:
                return best, None
        for t in self.first_pass[head:]:
            if t.key not in taken:
                return (t, None) if fits(t.config) else (None, "budget")
        best, blocked_any = self._race(statuses, taken, fits, cost_s)
        if best is not None:
            return best, None
        if running:
            return None, None
        return None, "budget" if blocked or blocked_any else "done"

    def _race(self, statuses, taken, fits, cost_s, studies=None) -> tuple[TrialSpec | None, bool]:
        """(the next trial of the open comparison whose repeat is worth the most, or None; whether
        an open one's repeat did not fit the budget), over ``analyse``'s ``statuses`` of
        ``studies`` (None: every study)."""
        best, best_key, blocked = None, (False, -1.0), False
        for st in statuses:
            if studies is not None and st.comp.study not in studies:
                continue
            if st.reason != OPEN or st.next_repeat is None or len(st.pairs) < self.n_min:
                continue
            missing = sorted(self._missing(st.comp, st.next_repeat, taken), key=lambda t: -cost_s(t.config))
            if not all(fits(t.config) for t in missing):
                blocked = True
                continue
            cost = sum(cost_s(t.config) for t in missing)
            value = float(
                self.value(
                    st.projected,
                    st.diff,
                    st.sd,
                    self.paired[st.comp.study],
                    cost,
                    open_comparisons=st.open_in_family,
                    n_max=self.n_max,
                )
            )
            value = value if math.isfinite(value) else 0.0  # an undefined value still lets it run, last
            # The headline findings' comparisons first, while one is open and fits; ties: racing order.
            key = (self.headline_first and st.comp.study in HEADLINE, value)
            if key > best_key:
                best, best_key = missing[0], key
        return best, blocked

    def _missing(self, comp: Comparison, r: int, taken) -> list[TrialSpec]:
        """Repeat r's trials of the comparison's cells that have not run (one, or two where the cells differ)."""
        cells = dict.fromkeys((comp.a.cell, comp.b.cell))
        return [self.cells[c][r] for c in cells if self.cells[c][r].key not in taken]

    def analyse(self, results: dict, running: set[str]) -> list[_Status]:
        """Every comparison's status, family by family in racing order."""
        out = []
        for study, fam in self.families.items():
            sts = [self._status(c, results, running) for c in fam]
            self._judge(sts, self.paired[study])
            out += sts
        return out

    def _status(self, c: Comparison, results: dict, running: set[str]) -> _Status:
        """The comparison's pairs in repeat order, up to the first one still running: a repeat
        with a side that failed (no value) is left out, as findings leaves out a missing pair."""
        ra, rb = self.cells[c.a.cell], self.cells[c.b.cell]
        top = min(self.n_max, len(ra.keys() & rb.keys()))
        pairs, projected, in_order, busy, next_repeat = [], 0, True, False, None
        for r in range(top):
            ka, kb = ra[r].key, rb[r].key
            done = [results.get(k) for k in (ka, kb)]
            run = [k in running for k in (ka, kb)]
            if not all(d is not None or x for d, x in zip(done, run)):
                next_repeat = r
                break
            if any(run):
                busy, in_order = True, False
                failed = any(d is not None and _value(d, s) is None for d, s in zip(done, (c.a, c.b)))
                projected += not failed
                continue
            va, vb = _value(done[0], c.a), _value(done[1], c.b)
            if va is not None and vb is not None:
                projected += 1
                if in_order:
                    pairs.append((va, vb))
        return _Status(c, pairs, projected, next_repeat, busy)

    def _judge(self, sts: list[_Status], paired: bool) -> None:
        """Resolved (the sequential rule with Holm over the family), futile, at max repeats or
        without results; the rest stay OPEN."""
        m = len(sts)
        n = np.array([len(s.pairs) for s in sts])
        width = max(1, int(n.max(initial=0)))
        a, b = np.full((m, width), np.nan), np.full((m, width), np.nan)
        for i, s in enumerate(sts):
            if s.pairs:
                a[i, : len(s.pairs)], b[i, : len(s.pairs)] = np.array(s.pairs).T
        done = sequential.resolved(a, b, paired, n=n, n_min=self.n_min, n_max=self.n_max)
        open_count = int(m - done.sum())
        for i, s in enumerate(sts):
            s.open_in_family = max(1, open_count)
            if len(s.pairs) >= 2:
                diff, _, _, _, sd = t_tests(a[i, : n[i]], b[i, : n[i]], paired, interval=False)
                s.diff, s.sd = float(diff), float(sd)
            if done[i]:
                s.reason = RESOLVED
            elif len(s.pairs) >= self.n_min and self._futile(s, paired, open_count):
                s.reason = FUTILE
            elif not s.running and len(s.pairs) < self.n_min and (s.next_repeat is None or s.next_repeat >= self.n_min):
                s.reason = NO_RESULT
            elif not s.running and s.next_repeat is None:
                s.reason = MAX_REPEATS

    def _futile(self, s: _Status, paired: bool, open_count: int) -> bool:
        return bool(
            sequential.futile(
                len(s.pairs),
                s.diff,
                s.sd,
                paired,
                effect=s.comp.paper_diff,
                open_comparisons=max(1, open_count),
                n_min=self.n_min,
                n_max=self.n_max,
            )
        )


def _value(values: dict, side: Side) -> float | None:
    v = values.get(str(side.epoch), {}).get(side.metric)
    return v if _finite(v) else None


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
