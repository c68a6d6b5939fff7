"""Space files: every value, distribution bound and size is checked as --set checks a value."""

import time

import pytest

from tactile_tune.errors import InputError
from tactile_tune.search_spaces import glove_grid, nshot, user

HEAD = "trainable: glove\nprofile: smoke\ntrials: 3\n"
# A billion 'x' through aliases: a repr of it in an error message would not end.
LAUGHS = (
    "[&a [x,x,x,x,x,x,x,x,x,x], &b [*a,*a,*a,*a,*a,*a,*a,*a,*a,*a], &c [*b,*b,*b,*b,*b,*b,*b,*b,*b,*b], "
    "&d [*c,*c,*c,*c,*c,*c,*c,*c,*c,*c], &e [*d,*d,*d,*d,*d,*d,*d,*d,*d,*d], "
    "&f [*e,*e,*e,*e,*e,*e,*e,*e,*e,*e], &g [*f,*f,*f,*f,*f,*f,*f,*f,*f,*f], *g]"
)
NUMBERS = ", ".join(str(i) for i in range(1, 91))


def _load(tmp_path, text, name="s.yaml"):
    path = tmp_path / name
    path.write_text(text)
    start = time.perf_counter()
    try:
        return user.load(path)
    finally:
        assert time.perf_counter() - start < 1


@pytest.mark.parametrize(
    "search, message",
    [
        # n_frames 1..2e9 reached 8.4 GB in 25 s listing the frame counts; the rest were accepted.
        ("n_frames: {randint: [1, 2000000000]}", "n_frames=2000000000 is out of range: must be <= 8"),
        ("dropout: {uniform: [0.5, 7]}", "dropout=7 is out of range: must be <= 0.99"),
        ("batch_size: {randint: [0, 2]}", "batch_size=0 is out of range: must be >= 1"),
        ("arch: {uniform: [0, 1]}", "arch is a name: search it with choice, not uniform"),
        ("lr: {loguniform: [1.0e-3, .inf]}", "bad loguniform bounds [0.001, inf]: need finite numbers"),
        ("lr_period: {uniform: [1, .nan]}", "bad uniform bounds [1, nan]: need finite numbers"),
        ("epochs: {uniform: [1, 5]}", "epochs is an integer: search it with randint or choice, not uniform"),
        ("lr: {randint: [0, 1]}", "lr is a number: search it with uniform or loguniform or choice, not randint"),
        ("n_frames: {randint: [1, 2.5]}", "bad value for n_frames: '2.5' is not int"),
        (
            f"lr: {{choice: {LAUGHS}}}",
            "choice values of lr must be numbers or names, got ['x', 'x', 'x', 'x', 'x', 'x', ...]",
        ),
        (f"lr: {{randint: {LAUGHS}}}", "randint takes [low, high], got [['x', 'x', 'x', 'x', 'x', 'x', ...], "),
    ],
)
def test_search_bounds_are_checked_as_set_checks_values(tmp_path, search, message):
    with pytest.raises(InputError) as e:
        _load(tmp_path, f"{HEAD}search: {{{search}}}\n")
    assert str(e.value).startswith(message) and len(str(e.value)) < 300


@pytest.mark.parametrize(
    "text, message",
    [
        ("grid: {lr: [.inf]}", "bad value for lr: 'inf' is not a finite number"),
        ("grid: {lr_period: [.inf]}", "bad value for lr_period: 'inf' is not a finite number"),
        (f"grid: {{lr: [{LAUGHS}]}}", "'lr' in grid in s.yaml must be a single number or name, got [["),
        # 1e9 repeats, or 90**4 grid points, were built one by one (minutes, then out of memory).
        (
            "repeats: 1000000000\ngrid: {lr: [0.001]}",
            "repeats=1000000000 in s.yaml is out of range: must be >= 1 and <= 1000",
        ),
        (
            f"grid: {{lr_period: [{NUMBERS}], epochs: [{NUMBERS}], batch_size: [{NUMBERS}], n_frames: [1, 2]}}",
            "the grid in s.yaml is 1458000 trials (90 x 90 x 90 x 2 values x 1 repeats); at most 10000",
        ),
    ],
)
def test_grid_values_and_sizes_are_bounded(tmp_path, text, message):
    with pytest.raises(InputError) as e:
        _load(tmp_path, f"trainable: glove\nprofile: smoke\n{text}\n")
    assert str(e.value).startswith(message) and len(str(e.value)) < 300


@pytest.mark.parametrize(
    "text, name, message",
    [
        (
            HEAD.replace("trials: 3", "trials: 1000000000") + "search: {lr: {loguniform: [1.0e-5, 1.0e-2]}}",
            "s.yaml",
            "--trials=1000000000 is out of range: must be <= 10000",
        ),
        # Deep nesting took 105 s to end in a RecursionError; a 5000-digit integer was a ValueError traceback.
        (
            "trainable: glove\ngrid: {lr: " + "[" * 5000 + "]" * 5000 + "}",
            "s.yaml",
            "bad YAML in s.yaml at line 2: exceeded maximum nesting depth",
        ),
        ("trainable: glove\ntrials: " + "9" * 5000, "s.yaml", "bad YAML in s.yaml: Exceeds the limit (4300 digits)"),
        (
            'trainable = "glove"\ngrid = {lr = ' + "[" * 5000 + "]" * 5000 + "}",
            "s.toml",
            "bad TOML in s.toml: nested too deeply",
        ),
        ('trainable = "glove"\ntrials = ' + "9" * 5000, "s.toml", "bad TOML in s.toml: Exceeds the limit"),
        ("# " + "x" * (64 << 10), "s.yaml", "is over 64 KiB; a space file is a few lines"),
    ],
)
def test_the_file_itself_is_bounded(tmp_path, text, name, message):
    with pytest.raises(InputError) as e:
        _load(tmp_path, text + "\n", name)
    assert message in str(e.value) and "\n" not in str(e.value)


def test_the_limits_are_those_of_set_on_both_sides(tmp_path):
    plan = _load(
        tmp_path,
        HEAD + "search: {n_frames: {randint: [1, 8]}, arch: {choice: [resnet18, resnet10_v1]},"
        " lr: {loguniform: [1.0e-5, 1.0]}, dropout: {uniform: [0, 0.99]}}\n",
    )
    assert plan.options["n_values"] == list(range(1, 9)) and plan.search.trials == 3
    with pytest.raises(InputError, match="^n_frames=9 is out of range: must be <= 8$"):
        _load(tmp_path, HEAD + "search: {n_frames: {randint: [1, 9]}}\n")
    grid = _load(
        tmp_path, "trainable: glove\nprofile: smoke\nrepeats: 100\ngrid: {epochs: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]}\n"
    )
    assert grid.total == 1000


@pytest.mark.parametrize("where, key", [("glove", "lr_period"), ("nshot", "margin")])
def test_set_refuses_infinite_values(where, key):
    # margin=inf made the contrastive loss infinite; lr_period=inf was a silent "no decay".
    with pytest.raises(InputError, match=rf"^bad value for {key}: 'inf' is not a finite number$"):
        glove_grid.plan("lr", "smoke", {key: "inf"}) if where == "glove" else nshot.plan("smoke", sets={key: "inf"})
