"""Shared test set-up: one on-disk cache root (JAX's persistent compilation cache and the
program cache in it save minutes on reruns), XLA without its backend optimisations, and
float64 for the modules that ask for it.

Compiling dominates the suite. ``--xla_backend_optimization_level=0`` roughly halves XLA's
compile time of the training programs here, and makes their (short) runs slower
(benchmarks/RESULTS.md); LLVM's optimisations do not change the arithmetic XLA asks for, and
the oracle tests hold at the same tolerances with it. Set ``ORCHID_TEST_XLA_OPT=1`` to test
with the optimisations.
"""

import os
import pathlib

if os.environ.get("ORCHID_TEST_XLA_OPT") != "1" and \
        "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                               " --xla_backend_optimization_level=0").strip()

import jax  # noqa: E402
import pytest  # noqa: E402

# the CLI, called in-process or in a subprocess, finds the same root
os.environ.setdefault("ORCHID_JAX_CACHE",
                      str(pathlib.Path(__file__).resolve().parents[1] / ".jax_cache"))
from orchid_jax.compile.xla_cache import setup_compilation_cache  # noqa: E402

setup_compilation_cache()
jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


# The files that compile the most, first: pytest-xdist (--dist loadfile) hands out files in
# collection order, so the two workers end together instead of one finishing a long file alone.
HEAVY_FIRST = ("test_train.py", "test_obs_norm.py", "test_brax.py", "test_distributed.py",
               "test_user_system.py", "test_program_cache.py", "test_search_storage.py",
               "test_mujoco_oracle.py", "test_gradcheck.py", "test_baselines.py",
               "test_tree_step.py", "test_design_space.py", "test_constraint_step.py",
               "test_cli.py", "test_resume.py", "test_legged_oracle.py", "test_render.py")


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(HEAVY_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


ALL_SYSTEMS = ("cartpole", "pendulum", "mountain_car", "balancer")


def systems(default=("cartpole",)):
    """Parameters over the four systems for a physics oracle: those in ``default`` run in
    the default suite, the others under ``-m slow`` (each oracle still runs on at least one
    system by default; every system compiles its own MJX programs)."""
    return [pytest.param(n, marks=() if n in default else pytest.mark.slow)
            for n in ALL_SYSTEMS]


@pytest.fixture(scope="module")
def x64_module():
    """float64 for one test module (``pytestmark = pytest.mark.usefixtures("x64_module")``);
    the previous setting is restored afterwards."""
    old = jax.config.jax_enable_x64
    jax.config.update("jax_enable_x64", True)
    yield
    jax.config.update("jax_enable_x64", old)


if os.environ.get("ORCHID_TEST_COMPILE_LOG"):
    # Where the suite's time goes: per test, seconds of JAX tracing, lowering and XLA
    # compiling in this process (subprocesses not counted), appended to the named file.
    import collections

    from jax import monitoring

    _compile_s = collections.Counter()

    def _listen(event, duration, **_):
        name = event.rsplit("/", 1)[-1]
        _compile_s.update({name: duration, name + "_count": 1})

    monitoring.register_event_duration_secs_listener(_listen)

    @pytest.fixture(autouse=True)
    def _log_compile_time(request):
        before = dict(_compile_s)
        yield
        spent = {k: v - before.get(k, 0.0) for k, v in _compile_s.items()}
        with open(os.environ["ORCHID_TEST_COMPILE_LOG"], "a") as f:
            f.write(f"{request.node.nodeid}\t" + "\t".join(
                f"{k}={spent.get(k, 0.0):.2f}" for k in (
                    "backend_compile_duration", "jaxpr_trace_duration",
                    "jaxpr_to_mlir_module_duration")) +
                f"\tcompiles={spent.get('backend_compile_duration_count', 0):.0f}\n")
