"""The racing Searcher on simulated trial results: no Ray cluster, no training.

The grid is the quick profile's real plan at 10 repeats (its keys, seeds and shared trials).  A
trial's simulated test top-1 is its cell's mean, plus a per-seed shift shared by every cell (what
pairing by seed removes), plus noise drawn from the trial's key, so a trial's values do not
depend on when it runs.  Trials take their ``relative_cost`` in seconds on a fake clock, on two
slots behind Ray's own ``ConcurrencyLimiter``.
"""

from __future__ import annotations

import json
import re
import zlib
from collections import Counter, defaultdict

import numpy as np
import pytest
from ray.tune.search import ConcurrencyLimiter, Searcher

from tactile_tune.orchestrator import racing
from tactile_tune.orchestrator.racing import RacingSearcher, rebuild
from tactile_tune.search_spaces import glove_grid
from tactile_tune.search_spaces.glove_grid import relative_cost

TRIALS = glove_grid.plan("all", "quick", {"repeats": "10"}).trials
BY_KEY = {t.key: t for t in TRIALS}
# lr 1e-3 against 1e-6 by 25 points with almost no noise: settled by the first pass.
LARGE = {"means": {"lr:0.001": 0.75, "lr:1e-06": 0.5}, "noise": {"lr:0.001": 0.001, "lr:1e-06": 0.001}}


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def cost(cfg: dict) -> float:
    return relative_cost(cfg)


class Sim:
    """Test top-1 (and cluster top-1) at each epoch a trial is read at."""

    def __init__(self, means=None, noise=None, seed_sd=0.05, noise_sd=0.01, fail=(), diverge=()):
        self.means, self.noise, self.fail, self.diverge = means or {}, noise or {}, fail, diverge
        self.seed_sd, self.noise_sd = seed_sd, noise_sd

    def results(self, cfg: dict) -> list[dict]:
        cell = f"{cfg['study']}:{cfg['value']}"
        shift = np.random.default_rng([7, cfg["seed"]]).normal(0, self.seed_sd)
        rng = np.random.default_rng([11, zlib.crc32(cfg["key"].encode())])
        sd = self.noise.get(cell, self.noise_sd)
        out = []
        for e in cfg["read_at"]:
            top1 = self.means.get(cell, 0.5) + shift + rng.normal(0, sd)
            out.append({"epoch": e, "val_top1": top1, "test_top1": top1, "test_cluster_top1": top1 + rng.normal(0, sd)})
        if cell in self.diverge:  # as train_glove reports a non-finite loss: no metrics, and it stops
            out = [{"epoch": 1, "diverged": 1.0, "train_loss": float("nan")}]
        return out


def searcher(clock=None, deadline=None, **kw) -> RacingSearcher:
    return RacingSearcher(TRIALS, cost_s=cost, deadline=deadline, clock=clock or Clock(), **kw)


def drive(s: RacingSearcher, sim: Sim, clock: Clock, slots: int = 2, until: int | None = None) -> list[tuple]:
    """Run the searcher as Tune would, to its end (or until ``until`` trials have ended and none
    is running); returns (start time, config) of every suggested trial."""
    lim = ConcurrencyLimiter(s, max_concurrent=slots)
    running, log, ended, i, finished = {}, [], 0, 0, False
    while True:
        while not finished and len(running) < slots and (until is None or ended + len(running) < until):
            out = lim.suggest(f"t{i:04d}")
            if out == Searcher.FINISHED:
                finished = True
            elif out is not None:
                cfg = out["trial"]
                running[f"t{i:04d}"] = (clock.t + cost(cfg), cfg)
                log.append((clock.t, cfg))
            i += 1
            if out is None:
                break
        if not running:
            return log
        tid = min(running, key=lambda k: (running[k][0], k))
        end, cfg = running.pop(tid)
        clock.t = end
        res = sim.results(cfg)
        for r in res:
            lim.on_trial_result(tid, r)
        lim.on_trial_complete(tid, result=res[-1], error=f"{cfg['study']}:{cfg['value']}" in sim.fail)
        ended += 1


def studies(t) -> set[str]:
    """The studies a trial stands for: its own and those that share it."""
    return {t.config["study"]} | {a.split(":")[0] for a in t.config.get("aliases", [])}


def stops(s: RacingSearcher) -> dict:
    return {(x.study, x.comparison): x for x in s.stops()}


def cell(cfg: dict) -> str:
    return f"{cfg['study']}:{cfg['value']}"


@pytest.fixture(scope="module")
def full_run():
    clock = Clock()
    s = searcher(clock)
    log = drive(s, Sim(**LARGE), clock)
    return s, log


def test_first_pass_runs_every_value_three_times_headline_studies_first():
    s = searcher()
    cfgs = []
    while (out := s.suggest(f"t{len(cfgs)}")) not in (None, Searcher.FINISHED):
        cfgs.append(out["trial"])
    assert out is None  # no result yet: it waits rather than race
    cells = {cell(t.config) for t in TRIALS}
    assert Counter(cell(c) for c in cfgs) == {c: 3 for c in cells}
    assert {c["repeat"] for c in cfgs} == {0, 1, 2}
    studies = [c["study"] for c in cfgs]
    # nframes (with its N = 1 run, which batch_size's 64 computes), then lr, then the rest
    first = [i for i, c in enumerate(cfgs) if c["study"] == "nframes" or "nframes:1" in c.get("aliases", [])]
    rest = [i for i, st in enumerate(studies) if st != "lr" and i not in first]
    assert first == list(range(len(first))) and max(first) < studies.index("lr") < min(rest)
    assert all(st != "lr" for st in studies[min(rest) :])
    # within a study, repeat by repeat
    nframes = [c["repeat"] for c in cfgs[: len(first)]]
    assert nframes == sorted(nframes)


def test_large_difference_resolves_in_the_first_pass(full_run):
    s, log = full_run
    row = stops(s)[("lr", "lr 0.001 vs lr 1e-06")]
    assert (row.reason, row.repeats) == (racing.RESOLVED, 3)
    assert row.diff == pytest.approx(0.25, abs=0.01)
    lr = [c for _, c in log if c["study"] == "lr"]
    assert len(lr) == 9  # three values, three repeats: no repeat added


def test_null_comparisons_are_raced_until_futile_or_max(full_run):
    s, log = full_run
    rows = stops(s)
    nulls = [r for k, r in rows.items() if k[0] != "lr"]
    assert all(r.reason in (racing.FUTILE, racing.MAX_REPEATS) for r in nulls)
    # the paper's 2.4-point difference keeps the architecture study worth racing past the first
    # pass, until the repeats so far leave it under a 10% chance (here: 6 repeats, at -0.2 points)
    arch = {k[1]: r for k, r in rows.items() if k[0] == "arch"}
    assert set(arch) == {"resnet10_v1 vs resnet18", "resnet10_v1 vs resnet18_3x3"}
    assert all(r.reason == racing.FUTILE and r.repeats > racing.N_MIN for r in arch.values())
    n_arch = Counter(c["value"] for _, c in log if c["study"] == "arch")
    assert n_arch["resnet10_v1"] == max(r.repeats for r in arch.values())  # the cell both share
    for other in ("resnet18", "resnet18_3x3"):
        # one repeat of a cell may be running when its comparison stops, and end after
        assert arch[f"resnet10_v1 vs {other}"].repeats <= n_arch[other] <= arch[f"resnet10_v1 vs {other}"].repeats + 1
    assert s.finished == "done"
    assert max(c["repeat"] for _, c in log) == 9  # repeat keys 0..9, never 10


def test_the_two_slots_stay_busy_through_the_race(full_run):
    s, log = full_run
    end = max(start + cost(c) for start, c in log)
    busy = sum(cost(c) for _, c in log)
    assert busy >= 0.97 * 2 * end  # running repeats count as done, so a second repeat starts beside them
    assert sum(c["repeat"] >= 3 for _, c in log) > 20  # a real race: 39 of the 81 trials are added repeats


def test_keys_are_the_grids_and_each_is_suggested_once(full_run):
    s, log = full_run
    keys = [c["key"] for _, c in log]
    assert len(keys) == len(set(keys)) and set(keys) <= BY_KEY.keys()
    for _, c in log:
        t = BY_KEY[c["key"]]
        assert c["key"].endswith(f"/repeat={c['repeat']}") and c == {**t.config, "key": t.key, "run_name": t.run_name}
    repeats = defaultdict(set)
    for _, c in log:
        repeats[cell(c)].add(c["repeat"])
    assert all(r == set(range(len(r))) for r in repeats.values())  # repeat=3, 4, ... in turn, no gap


def test_a_paired_comparisons_cells_share_each_repeats_seed(full_run):
    s, log = full_run
    seeds = {(cell(c), c["repeat"]): c["seed"] for _, c in log}
    for fam in s.racing.families.values():
        for comp in fam:
            ra = {r for (c, r) in seeds if c == comp.a.cell}
            rb = {r for (c, r) in seeds if c == comp.b.cell}
            assert ra & rb == set(range(stops(s)[(comp.study, comp.comparison)].repeats)) | (ra & rb)
            assert all(seeds[(comp.a.cell, r)] == seeds[(comp.b.cell, r)] == r for r in ra & rb)
    assert all(s.racing.paired.values())
    # a raced repeat runs both cells of the comparison (the shared resnet10_v1 cell as far as the
    # longer race); at most one repeat of a cell was running when its comparison stopped
    shared = {r for (c, r) in seeds if c == "arch:resnet10_v1"}
    for other in ("arch:resnet18", "arch:resnet18_3x3"):
        assert len({r for (c, r) in seeds if c == other} - shared) <= 1


def test_the_deadline_stops_it_within_the_budget():
    clock = Clock()
    first_pass = sum(cost(t.config) for t in TRIALS if t.repeat < 3) / 2
    deadline = 0.6 * first_pass  # two slots: the first pass cannot fit
    s = searcher(clock, deadline=deadline)
    log = drive(s, Sim(**LARGE), clock)
    assert all(start + cost(c) <= deadline for start, c in log)
    assert clock.t <= deadline and s.finished == "budget"
    assert s.suggest("after") == Searcher.FINISHED
    reasons = Counter(r.reason for r in s.stops())
    assert reasons[racing.NOT_RUN] > 0  # the studies the budget never reached
    assert stops(s)[("lr", "lr 0.001 vs lr 1e-06")].reason == racing.RESOLVED  # headline studies ran first


def test_a_budget_that_ends_in_the_race_leaves_open_comparisons_at_budget():
    clock = Clock()
    full = Clock()
    drive(searcher(full), Sim(**LARGE), full)
    s = searcher(clock, deadline=0.8 * full.t)
    log = drive(s, Sim(**LARGE), clock)
    assert all(start + cost(c) <= 0.8 * full.t for start, c in log)
    assert s.finished == "budget"
    assert racing.BUDGET in {r.reason for r in s.stops()}


def test_save_restore_and_rebuild_from_the_record_give_the_same_next_suggestion(tmp_path):
    clock = Clock()
    s = searcher(clock)
    drive(s, Sim(**LARGE), clock, until=60)  # into the race, nothing running
    assert len(s.results) == 60 and not s.running
    path = tmp_path / "searcher-state-x.pkl"
    s.save(str(path))
    restored = searcher(clock)
    restored.restore(str(path))
    assert json.loads(path.read_text()) == restored.get_state()
    records = [(BY_KEY[k].config | {"key": k}, v) for k, v in reversed(list(s.results.items()))]  # any order
    rebuilt = rebuild(TRIALS, records, cost_s=cost, clock=clock)
    nxt = [x.suggest("next")["trial"]["key"] for x in (s, restored, rebuilt)]
    assert nxt[0] == nxt[1] == nxt[2]
    assert int(re.search(r"repeat=(\d+)$", nxt[0]).group(1)) >= 3
    assert rebuilt.stops() == restored.stops()


def test_a_restored_searcher_goes_on_with_the_trials_that_were_running():
    clock = Clock()
    s = searcher(clock)
    drive(s, Sim(**LARGE), clock, until=40)
    a, b = s.suggest("ra"), s.suggest("rb")
    restored = searcher(clock)
    restored.set_state(json.loads(json.dumps(s.get_state())))
    for tid, out in (("ra", a), ("rb", b)):
        res = Sim(**LARGE).results(out["trial"])
        restored.on_trial_complete(tid, result=res[-1])
    assert {a["trial"]["key"], b["trial"]["key"]} <= restored.results.keys() and not restored.running


@pytest.mark.parametrize("how", ["fail", "diverge"])
def test_a_cell_whose_trials_fail_gets_no_more_repeats(how):
    clock = Clock()
    s = searcher(clock)
    log = drive(s, Sim(**LARGE, **{how: ("dropout:0.1",)}), clock)
    assert stops(s)[("dropout", "p 0.4 vs p 0.1")].reason == racing.NO_RESULT
    assert sum(cell(c) == "dropout:0.1" for _, c in log) == 3
    assert all(not v for k, v in s.results.items() if "dropout=0.1" in k)


def test_the_next_repeat_is_the_open_comparison_worth_most_per_second():
    from tactile_tune.reports import sequential

    clock = Clock()
    s = searcher(clock, headline_first=False)
    drive(s, Sim(**LARGE), clock, until=len(s.racing.first_pass))  # the first pass, nothing running

    def best(cost_s):
        values = {}
        for st in s.racing.analyse(s.results, set()):
            if st.reason == racing.OPEN:
                missing = s.racing._missing(st.comp, st.next_repeat, s.results.keys())
                c = sum(cost_s(t.config) for t in missing)
                paired = s.racing.paired[st.comp.study]
                v = sequential.lookahead_value(
                    st.projected, st.diff, st.sd, paired, c, open_comparisons=st.open_in_family
                )
                values[st.comp] = float(v)
        assert len(values) >= 2  # a real choice
        top = max(values, key=values.get)
        return {top.a.cell, top.b.cell}

    expect = best(cost)
    assert cell(s.suggest("x")["trial"]) in expect
    # The same state with that comparison's trials a thousand times dearer: its repeat is no longer
    # worth the most.
    dear = lambda cfg: cost(cfg) * (1e3 if cell(cfg) in expect else 1)  # noqa: E731
    other = RacingSearcher(TRIALS, cost_s=dear, clock=clock, headline_first=False)
    other.set_state({**s.get_state(), "running": {}})
    assert expect != best(dear)
    assert cell(other.suggest("y")["trial"]) in best(dear)


def test_first_pass_seconds_count_what_has_not_run():
    clock = Clock()
    s = searcher(clock)
    total = sum(cost(t.config) for t in TRIALS if t.repeat < 3)
    assert s.first_pass_s() == pytest.approx(total)
    drive(s, Sim(**LARGE), clock, until=10)
    assert s.first_pass_s() == pytest.approx(total - sum(cost(BY_KEY[k].config) for k in s.results))


def test_ray_checkpoints_and_restores_it_through_its_wrappers(tmp_path):
    """Ray's own path (SearchGenerator.save_to_dir / restore_from_dir), as a Tune experiment
    checkpoint and Tuner.restore take it: the racing state in JSON, the limiter's live trials."""
    from ray.tune.search import SearchGenerator

    clock = Clock()
    s = searcher(clock)
    drive(s, Sim(**LARGE), clock, until=30)
    gen = SearchGenerator(ConcurrencyLimiter(s, max_concurrent=2))
    live = gen.searcher.suggest("live")["trial"]["key"]
    gen.save_to_dir(str(tmp_path), session_str="x")
    state = json.loads((tmp_path / "searcher-state-x.pkl").read_text())
    assert state["running"] == {"live": live} and len(state["results"]) == 30
    fresh = SearchGenerator(ConcurrencyLimiter(searcher(clock), max_concurrent=2))
    fresh.restore_from_dir(str(tmp_path))
    assert fresh.searcher.live_trials == {"live"}
    assert fresh.searcher.searcher.get_state() == s.get_state()
    assert fresh.searcher.suggest("n1")["trial"]["key"] == gen.searcher.suggest("n1")["trial"]["key"]


def test_it_pickles_as_tuner_pkl_keeps_it():
    """Tuner pickles its TuneConfig, search_alg included, for Tuner.restore."""
    from ray import cloudpickle

    clock = Clock()
    s = searcher(clock)
    drive(s, Sim(**LARGE), clock, until=50)
    copy = cloudpickle.loads(cloudpickle.dumps(s))
    assert copy.get_state() == s.get_state()
    assert copy.suggest("a")["trial"]["key"] == s.suggest("a")["trial"]["key"]


def test_a_user_space_files_grid_is_raced_against_its_reference():
    from pathlib import Path

    from tactile_tune.search_spaces import user

    grid = {"lr": [0.001, 0.01], "batch_size": [32, 64]}
    spec = {"trainable": "glove", "grid": grid, "repeats": 10, "profile": "smoke"}
    plan = user.glove_plan(spec, Path("my.yaml"), 1, {})
    s = RacingSearcher(plan.trials, cost_s=cost, references={"my": "lr=0.01,batch_size=64"})
    (fam,) = s.racing.families.values()
    assert len(fam) == 3 and all(c.b.cell == "my:lr=0.01,batch_size=64" for c in fam)
    assert len(s.racing.first_pass) == 12 and s.racing.paired["my"]


def test_another_value_rule_can_be_given():
    """``value`` replaces repeat_value: here one that prefers the architecture study."""
    clock = Clock()

    def arch_first(n, diff, sd, paired, cost_s, open_comparisons=1, n_max=10):
        return 1.0 if cost_s == 21.0 else 0.0  # an arch repeat: both ResNets' trials, 14 + 7 units

    s = searcher(clock, value=arch_first, headline_first=False)
    drive(s, Sim(**LARGE), clock, until=len(s.racing.first_pass))
    assert s.suggest("x")["trial"]["study"] == "arch"


def test_the_headline_findings_are_raced_first():
    """After the first pass the repeats go to the open headline comparisons (nframes and cluster
    here: lr resolved in the first pass), cheaper ones elsewhere waiting, until none is open."""
    clock = Clock()
    s = searcher(clock)
    log = drive(s, Sim(**LARGE), clock)
    raced = [c for _, c in log if c["repeat"] >= racing.N_MIN]
    first_other = next(i for i, c in enumerate(raced) if c["study"] != "nframes")
    assert first_other > 0 and all(c["study"] == "nframes" for c in raced[:first_other])
    headline = [r for k, r in stops(s).items() if k[0] in racing.HEADLINE]
    # every headline comparison was settled (resolved or futile) before another study got a repeat
    assert all(r.reason in (racing.RESOLVED, racing.FUTILE) for r in headline)
    # without the rule, the first raced repeat is elsewhere: the rule is what put nframes first
    other = searcher(Clock(), headline_first=False)
    plain = [c for _, c in drive(other, Sim(**LARGE), other.clock) if c["repeat"] >= racing.N_MIN]
    assert plain[0]["study"] != "nframes"


# N=2 against N=1 by 5 points with a paired sd of about 1.4: open at 3 repeats under the
# sequential rule's first look, resolved after a few more.
OPEN_HEADLINE = {"means": {**LARGE["means"], "nframes:2": 0.55}, "noise": LARGE["noise"]}


def test_a_budget_short_of_the_first_pass_cuts_the_other_studies_not_the_headline_repeats():
    """The headline studies' first pass, then their racing, then the other studies' first pass:
    a budget with room for the headline findings' first pass and half the rest gives N=2 vs N=1
    the repeats it needs and leaves other studies 'not run: budget'.  With the whole first pass
    first (headline_first off), the same budget ends inside it and N=2 vs N=1 keeps 3 repeats."""
    probe = searcher()
    head = probe.racing.first_pass[: probe.racing.headline_trials]
    rest = probe.racing.first_pass[probe.racing.headline_trials :]
    assert all(studies(t) & set(racing.HEADLINE) for t in head) and rest
    assert not any(studies(t) & set(racing.HEADLINE) for t in rest)
    deadline = (sum(cost(t.config) for t in head) + 0.5 * sum(cost(t.config) for t in rest)) / 2

    def run(**kw):
        clock = Clock()
        s = searcher(clock, deadline=deadline, **kw)
        log = drive(s, Sim(**OPEN_HEADLINE), clock)
        assert s.finished == "budget" and all(start + cost(c) <= deadline for start, c in log)
        return stops(s), log

    rows, log = run()
    n2 = rows[("nframes", "N=2 vs N=1")]
    assert n2.reason == racing.RESOLVED and n2.repeats > racing.N_MIN, n2
    assert racing.NOT_RUN in {r.reason for k, r in rows.items() if k[0] not in racing.HEADLINE}
    # every raced headline repeat started before the other studies' first pass ended
    rest_keys = {t.key for t in rest}
    started_rest = [i for i, (_, c) in enumerate(log) if c["key"] in rest_keys]
    raced = [i for i, (_, c) in enumerate(log) if c["repeat"] >= racing.N_MIN]
    assert raced and started_rest and min(raced) < max(started_rest)
    plain, _ = run(headline_first=False)
    assert plain[("nframes", "N=2 vs N=1")].repeats == racing.N_MIN


def test_a_headline_study_without_claims_does_not_take_other_studies_into_the_headline_block():
    """On smoke data the lr study has no claim (2 values, the paper's best not among them), so
    it comes after the claimed studies: the headline block is nframes' trials alone."""
    smoke = glove_grid.plan("all", "smoke", {"repeats": "10"}).trials
    r = RacingSearcher(smoke, cost_s=cost, clock=Clock()).racing
    assert "lr" not in r.families and r.study_order.index("lr") > r.study_order.index("optimized")
    head = r.first_pass[: r.headline_trials]
    assert head and all("nframes" in studies(t) for t in head)
