"""Suite-wide settings.

* hypothesis without its per-example deadline (a property test's first example may pay
  for loading or compiling a numba function: 0.4 s was measured on a loaded machine, a
  flaky failure at the default 200 ms). Tests keep their own ``max_examples``.
* Subprocesses (``python -m tiltcli ...`` from a temporary directory) import the same
  tiltcli as this process: its folder goes first on ``PYTHONPATH``. Without it a stale
  non-editable copy in site-packages (left by an earlier ``pip install .``) silently
  shadowed an editable checkout, and the CLI tests flew old code.
* Every test module belongs to one layer (:data:`TEST_LAYERS`), given to its tests as a
  marker: ``unit`` (one function or module, no CLI), ``cli`` (spawns the command or calls
  its app function end to end: messages, exit codes, files), ``regression`` (the paper's
  and the issues' claims, golden numbers and campaigns) and ``bench`` (start-up, compile
  and cost budgets, the benchmarks' neighbours). ``pytest -m unit`` runs one layer; a
  module missing from the table stops the collection.
"""

import os
from pathlib import Path

import pytest
from hypothesis import settings

import tiltcli

settings.register_profile("tiltcli", deadline=None)
settings.load_profile("tiltcli")

_HERE = str(Path(tiltcli.__file__).resolve().parents[1])
os.environ["PYTHONPATH"] = os.pathsep.join(
    p for p in (_HERE, os.environ.get("PYTHONPATH", "")) if p
)

_LAYER_MODULES = {
    "unit": """allocation atmosphere config engine_shortcuts engine_summary estimate_plot
        estimation estimator_consistency estimator_engine estimator_parity estimator_sigma
        gust_fields gusts integrator jury law layers linear_model optimize_model
        params_layout power_limit requests rerun_views routh scenarios step step_metrics
        structure trim""",
    "cli": """cli cli_output cli_vocabulary compile_notice config_layers dask_cluster durable
        exit_codes figure_bounds figure_io formats_export hostile hostile_round2
        hostile_round3 messages_round4 readme_examples replay report rerun rerun_runs
        resume rundir tables_80 waiting""",
    "regression": """api back_conversion campaign corridor estimator_campaign
        estimator_faults fault_estimator_map faults law_back near_bound optimize
        tunecheck""",
    "bench": "aot numba_cache rerun_cost startup",
}
#: test module (without ``test_``) -> its layer
TEST_LAYERS = {m: layer for layer, ms in _LAYER_MODULES.items() for m in ms.split()}

#: tests measured over 10 s in the full suite (2026-12-25 14:38, two workers) that carry
#: no ``slow`` mark of their own (parametrised cases among them): marked slow here
MEASURED_SLOW = {
    "test_figure_bounds.py::test_every_figure_keeps_its_labels_and_legends_in_view[fault-map]",
    "test_resume.py::test_interrupted_twice_then_resumed_is_byte_identical",
    "test_resume.py::test_error_mid_campaign_keeps_the_flown_runs",
    "test_linear_model.py::test_margins_agree_with_an_independent_python_control_model",
    "test_aot.py::test_a_cached_command_is_the_same_without_numba[command1-files1]",
    "test_hostile.py::test_a_viewer_that_never_answers_does_not_hang"
    "[gust-campaign-stalls-after-hello]",
}


def pytest_configure(config: pytest.Config) -> None:
    for layer in _LAYER_MODULES:
        config.addinivalue_line("markers", f"{layer}: a test of the {layer} layer (conftest)")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        name = item.path.stem.removeprefix("test_")
        if name not in TEST_LAYERS:
            raise pytest.UsageError(f"tests/{item.path.name}: give it a layer in TEST_LAYERS")
        item.add_marker(TEST_LAYERS[name])
        if item.nodeid.removeprefix("tests/") in MEASURED_SLOW:
            item.add_marker(pytest.mark.slow)
