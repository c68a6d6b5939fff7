"""Shared fixtures: one loopback Ray instance and telemetry off for the whole session."""

import os
import sys

# Before anything imports ray or mlflow.
os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
os.environ["MLFLOW_DISABLE_TELEMETRY"] = "true"
os.environ.pop("MLFLOW_TRACKING_URI", None)
os.environ.pop("RAY_ADDRESS", None)

import pytest  # noqa: E402

# Unit tests (outside tests/e2e/) measured over about 4 s on 2 cores (2026-12-24, --durations):
# they start a real Ray, real CLI processes or long simulations, so they join the slow tier and
# the developer's loop (-m "not slow") stays within 3 minutes (docs/testing.md). CI runs them all.
SLOW_UNITS = {
    "orchestrator/test_overwrite_safety.py::test_overwrite_of_a_does_not_delete_another_sweep_called_a_best",
    "reports/test_sequential.py::test_no_true_difference_resolves_at_most_5_percent_of_adaptive_studies",
    "reports/test_sequential.py::test_a_budgeted_race_closed_out_resolves_at_most_5_percent_of_null_studies",
    "reports/test_sequential.py::test_a_budgeted_race_resolves_what_the_fixed_design_of_its_first_pass_does_and_more",
    "orchestrator/test_interrupt.py::test_sigterm_is_taken_back_from_ray_init",
    "trainables/test_glove.py::test_train_glove_runs_an_epoch_and_checkpoints_it",
    "data/test_degenerate_files.py::test_a_glove_file_without_test_recordings_is_refused_before_any_trial",
    "orchestrator/test_resume_safety.py::test_resume_refuses_a_state_folder_others_can_write",
    "reports/test_seed_agreement.py::test_two_runs_side_by_side",
    "tracking/test_glove_artifacts.py::test_the_cluster_files_are_logged_with_the_datasets_they_were_fitted_on",
    "reports/test_console.py::test_report_prints_the_findings",
}
TESTS = os.path.dirname(os.path.abspath(__file__))


def pytest_collection_modifyitems(config, items):
    """Mark the listed unit tests slow, by name (every parametrization), not by hand."""
    for item in items:
        rel = os.path.relpath(str(item.path), TESTS).replace(os.sep, "/")
        if f"{rel}::{item.originalname}" in SLOW_UNITS:
            item.add_marker(pytest.mark.slow)


@pytest.fixture(autouse=True)
def _no_tracking_uri_leaks():
    """A test that calls ``mlflow.set_tracking_uri`` (which also exports MLFLOW_TRACKING_URI)
    must not hand its store to the next test: the CLI would read it as the user's choice."""
    yield
    if "mlflow" in sys.modules:
        sys.modules["mlflow"].set_tracking_uri(None)  # unsets the variable too
    os.environ.pop("MLFLOW_TRACKING_URI", None)


@pytest.fixture(scope="session")
def ray_address():
    """A single local Ray instance on 127.0.0.1, shared by every test that needs one."""
    import ray

    from tactile_tune.orchestrator.ray_session import connect

    address = connect(None, num_cpus=2)
    assert address.startswith("127.0.0.1:")
    yield address
    ray.shutdown()


@pytest.fixture(scope="session")
def data_cache(tmp_path_factory):
    """Synthetic data and K-means fits, generated once per session."""
    return tmp_path_factory.mktemp("cache")


@pytest.fixture
def cli(tmp_path, monkeypatch, data_cache):
    """Invoke the real CLI in-process from a temporary working directory."""
    from click.testing import CliRunner

    from tactile_tune.cli import main

    monkeypatch.chdir(tmp_path)
    # Share generated data across tests: the cache directory defaults to ./.tactile_tune.
    (tmp_path / ".tactile_tune").symlink_to(data_cache, target_is_directory=True)

    def invoke(*args):
        return CliRunner().invoke(main, list(args), catch_exceptions=False)

    return invoke


@pytest.fixture
def tiny_bundle():
    """``tiny_bundle(n_frames)``: a hand-made glove bundle with cluster selections for N = 1 and
    ``n_frames`` (tests/glove_bundles.py)."""
    from tests.glove_bundles import tiny_bundle

    return tiny_bundle
