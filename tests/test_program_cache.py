"""The on-disk program cache: a hit loads without tracing, in this process and in a fresh
one (LAPACK kernels included); anything the key covers that changes compiles again; a
damaged entry warns, recompiles and is rewritten; ``ORCHID_JAX_PROGRAM_CACHE=0`` stores
nothing; a CLI run on a warm cache loads its three programs and writes the same metrics.

The probes are tiny functions (milliseconds to compile); the CLI test uses the ``fast``
system.
"""

import csv
import os
import pathlib
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.experimental.compilation_cache import compilation_cache
from jax.sharding import Mesh, NamedSharding, PartitionSpec

import orchid_jax
from orchid_jax.compile import program_store
from orchid_jax.compile import compiler
import _program_cache_child as child
from _cli import run_cli

HERE = pathlib.Path(__file__).resolve().parent
SPEC = (jax.ShapeDtypeStruct((3,), np.float32),)
DESC = {"probe": "2 sin(x) + 1", "version": 1}
X = np.array([0.0, 0.5, -2.0], np.float32)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """An empty cache root, the program cache on; the program directory."""
    monkeypatch.setenv("ORCHID_JAX_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv(program_store.ENV_VAR, raising=False)
    return tmp_path / "cache" / "programs"


class Counted:
    """``2 sin(x) + 1``, counting how often JAX traces it."""

    def __init__(self):
        self.traces = 0

    def __call__(self, x):
        self.traces += 1
        return 2.0 * jnp.sin(x) + 1.0


def _build(fn, specs=SPEC, description=DESC, **kw):
    """``fn`` built through the cache; a fresh wrapper each time, so that JAX's in-memory
    trace cache cannot stand in for the program cache."""
    with compiler.Compiler(quiet=True) as comp:
        return comp.add("probe", lambda *a: fn(*a), specs, description=description, **kw)


def _entries(cache):
    return sorted(cache.glob("*.bin")) if cache.exists() else []


def test_a_hit_loads_without_tracing(cache):
    f = Counted()
    cold = _build(f)
    assert (f.traces, cold.cached) == (1, False) and len(_entries(cache)) == 1
    warm = _build(f)
    assert (f.traces, warm.cached, warm.trace_s) == (1, True, 0.0)
    np.testing.assert_array_equal(np.asarray(warm(X)), np.asarray(cold(X)))
    np.testing.assert_allclose(np.asarray(warm(X)), 2 * np.sin(X) + 1, rtol=1e-6)
    assert jax.tree.structure(warm.out_shapes) == jax.tree.structure(cold.out_shapes)


@pytest.mark.parametrize("change", ["description", "shape", "dtype", "sources", "XLA_FLAGS"])
def test_a_changed_key_compiles_again(cache, monkeypatch, change):
    f = Counted()
    _build(f)
    specs, desc = SPEC, DESC
    if change == "description":
        desc = dict(DESC, version=2)
    elif change == "shape":
        specs = (jax.ShapeDtypeStruct((4,), np.float32),)
    elif change == "dtype":
        specs = (jax.ShapeDtypeStruct((3,), np.int32),)
    elif change == "sources":
        monkeypatch.setattr(program_store, "_package_sources", lambda: "edited")
    else:
        monkeypatch.setenv("XLA_FLAGS", os.environ.get("XLA_FLAGS", "") + " --xla_dump_to=/x")
    again = _build(f, specs, desc)
    assert (f.traces, again.cached) == (2, False) and len(_entries(cache)) == 2


class _Aux:
    """Static data of a pytree node whose repr shows only an address (as MJX's wrapped
    numpy arrays in ``Contact``)."""

    def __init__(self, ids):
        self.ids = np.asarray(ids)

    def __eq__(self, other):
        return isinstance(other, _Aux) and np.array_equal(self.ids, other.ids)

    def __hash__(self):
        return hash(self.ids.tobytes())


class _Node:
    def __init__(self, x, aux):
        self.x, self.aux = x, aux


jax.tree_util.register_pytree_node(_Node, lambda n: ((n.x,), n.aux),
                                   lambda aux, ch: _Node(ch[0], aux))


def test_key_reads_a_trees_static_data_by_content():
    """Equal static data in another object (another process, or unpickled from an entry)
    gives the same key; other static data another key."""
    x = jax.ShapeDtypeStruct((2,), np.float32)
    k = program_store.key("p", DESC, (_Node(x, _Aux([1, 2])),))
    assert program_store.key("p", DESC, (_Node(x, _Aux([1, 2])),)) == k
    assert program_store.key("p", DESC, (_Node(x, _Aux([1, 3])),)) != k


def test_key_tells_descriptions_apart_by_type_and_content():
    def k(d):
        return program_store.key("p", d, SPEC)

    descs = [{"v": 1.0}, {"v": "1.0"}, {"v": 1}, {"v": True}, [["v", 1.0]], {"v": float("nan")},
             {"v": np.array([1.0, 2.0])}, {"v": np.array([1.0, 2.5])},
             {"v": np.array([1.0, 2.0], np.float32)}]
    assert len({k(d) for d in descs}) == len(descs)
    assert k({"v": np.array([1.0, 2.0])}) == k({"v": np.array([1.0, 2.0])})
    assert k({"a": 1, "b": 2}) == k({"b": 2, "a": 1})


def test_sources_digest_sees_python_files_only(tmp_path):
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "a.py").write_text("x = 1\n")
    (tmp_path / "notes.txt").write_text("a")
    before = program_store.sources_digest(tmp_path)
    (tmp_path / "notes.txt").write_text("b")
    assert program_store.sources_digest(tmp_path) == before
    (tmp_path / "pkg" / "a.py").write_text("x = 2\n")
    edited = program_store.sources_digest(tmp_path)
    assert edited != before
    (tmp_path / "pkg" / "a.py").rename(tmp_path / "pkg" / "b.py")
    assert program_store.sources_digest(tmp_path) not in (before, edited)


def test_the_key_covers_every_module_of_the_package():
    """The package digest reads the whole orchid_jax package, not just the compile layer: a
    changed trainer must not load programs compiled from the old one."""
    import orchid_jax
    from orchid_jax.learn import trainer

    root = program_store.PACKAGE_ROOT
    assert root == pathlib.Path(orchid_jax.__file__).resolve().parent
    assert pathlib.Path(trainer.__file__).resolve().is_relative_to(root)
    assert program_store._package_sources() == program_store.sources_digest(root)


def test_code_digest_reads_user_classes_files(tmp_path, monkeypatch):
    mod = tmp_path / "_user_env_for_digest.py"
    mod.write_text("import orchid_jax\nclass Base(orchid_jax.Env):\n    pass\n"
                   "class Robot(Base):\n    pass\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    import _user_env_for_digest as user

    d = program_store.code_digest(user.Robot)
    assert set(d) == {"_user_env_for_digest:Robot", "_user_env_for_digest:Base"}
    mod.write_text(mod.read_text() + "# edited\n")
    assert program_store.code_digest(user.Robot) != d
    assert program_store.code_digest(orchid_jax.envs.Fast) == {}
    assert program_store.code_digest(type("Typed", (), {"__module__": "not_a_module"})) is None


def _damage(path, how, other):
    data = path.read_bytes()
    if how == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif how == "flipped byte":
        i = len(data) - 100
        path.write_bytes(data[:i] + bytes([data[i] ^ 0xFF]) + data[i + 1:])
    elif how == "foreign file":
        path.write_bytes(b"\x89PNG\r\n\x1a\n" + data[8:])
    else:  # another key's (valid) entry under this key's name
        path.write_bytes(other.read_bytes())


@pytest.mark.parametrize("how", ["truncated", "flipped byte", "foreign file", "other key"])
def test_a_damaged_entry_warns_recompiles_and_is_rewritten(cache, capsys, how):
    f = Counted()
    _build(Counted(), description=dict(DESC, version="other"))
    other = _entries(cache)[0]
    _build(f)
    entry = next(p for p in _entries(cache) if p != other)
    _damage(entry, how, other)
    capsys.readouterr()
    again = _build(f)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("warning: ") and "compiling it again" in err[0]
    assert (f.traces, again.cached) == (2, False)
    np.testing.assert_allclose(np.asarray(again(X)), 2 * np.sin(X) + 1, rtol=1e-6)
    third = _build(f)  # the entry was rewritten: it loads again
    assert (f.traces, third.cached) == (2, True)
    assert capsys.readouterr().err == ""


def test_turned_off_by_the_environment_variable(cache, monkeypatch):
    f = Counted()
    _build(f)
    monkeypatch.setenv(program_store.ENV_VAR, "0")
    assert not _build(f).cached and f.traces == 2  # an existing entry is not read
    for p in _entries(cache):
        p.unlink()
    _build(f)
    assert f.traces == 3 and _entries(cache) == []  # nor is anything stored


def test_the_least_recently_used_entries_go_when_over_the_size_limit(cache, monkeypatch):
    """Over the limit, the entries last used longest ago are deleted; loading one counts
    as using it; the entry just written stays even when it alone is over the limit."""
    f = Counted()
    builds, path = {}, {}
    for name in "ab":
        before = set(_entries(cache))
        builds[name] = _build(f, description=dict(DESC, name=name))
        (path[name],) = set(_entries(cache)) - before
    for age, name in enumerate("ab"):  # a older than b, both long ago
        os.utime(path[name], (1e9 + age, 1e9 + age))
    assert _build(f, description=dict(DESC, name="a")).cached  # a used now
    size = max(p.stat().st_size for p in path.values())
    monkeypatch.setenv(program_store.LIMIT_VAR, str(2.5 * size / 2**20))
    _build(f, description=dict(DESC, name="c"))  # three entries: one must go
    assert not path["b"].exists() and path["a"].exists() and len(_entries(cache)) == 2
    monkeypatch.setenv(program_store.LIMIT_VAR, "1e-6")  # a byte: only the newest stays
    newest = _build(f, description=dict(DESC, name="d"))
    assert len(_entries(cache)) == 1 and not newest.cached
    assert _build(f, description=dict(DESC, name="d")).cached
    assert f.traces == 4 and all(not p.cached for p in builds.values())


@pytest.mark.parametrize("value", ["0", "-5", "lots", "nan"])
def test_a_bad_size_limit_fails_before_compiling(cache, monkeypatch, value):
    monkeypatch.setenv(program_store.LIMIT_VAR, value)
    f = Counted()
    with pytest.raises(ValueError, match=program_store.LIMIT_VAR + " must be a positive"):
        _build(f)
    assert f.traces == 0 and _entries(cache) == []


def test_not_stored_without_description_sharded_or_impure(cache):
    f = Counted()
    _build(f, description=None)
    _build(f, sharding=NamedSharding(Mesh(np.array(jax.devices()[:1]), ("b",)),
                                     PartitionSpec("b")))

    def printing(x):
        jax.debug.callback(np.asarray, x)
        return x + 1.0

    _build(printing)
    assert f.traces == 2 and _entries(cache) == []


def _child(mode, out):
    """The probe in a fresh process that sees two CPU devices."""
    path = os.pathsep.join([str(pathlib.Path(orchid_jax.__file__).parents[1]), str(HERE),
                            os.environ.get("PYTHONPATH", "")])
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=2"
    proc = subprocess.run(
        [sys.executable, str(HERE / "_program_cache_child.py"), mode, str(out)],
        env=dict(os.environ, PYTHONPATH=path, XLA_FLAGS=flags.strip(),
                 TF_CPP_MIN_LOG_LEVEL="3"),
        capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"{mode}: rc {proc.returncode}: {proc.stderr[-3000:]}"
    return np.load(out)


@pytest.mark.slow  # by default test_cli_warm_run_loads_all_programs_... loads in a fresh process
def test_fresh_process_loads_a_program_with_lapack_calls(cache, tmp_path):
    """Three pitfalls, each of which once broke loading: jaxlib registers its LAPACK
    kernels when a factorisation is first lowered, and a loaded program is not lowered
    (without ``program_store._register_kernels`` the loading process segfaults, rc -11);
    an executable that JAX took from its persistent cache serialises without its kernels
    (without ``program_store.fresh_compile`` the loaded copy fails: "Function ... not
    found"); and a single-device program loaded onto every device of a process that has
    several expects one input per device ("Expected args ... to have 2 shards")."""
    stored = _child("store", tmp_path / "stored.npz")
    loaded = _child("load", tmp_path / "loaded.npz")
    assert not stored["cached"] and bool(loaded["cached"]), "the second process compiled"
    np.testing.assert_array_equal(loaded["x_chol"], stored["x_chol"])
    np.testing.assert_array_equal(loaded["x_lu"], stored["x_lu"])
    a, b = child.inputs()
    m = a.astype(np.float64) @ a.T + 4 * np.eye(4)
    np.testing.assert_allclose(loaded["x_lu"], np.linalg.solve(m, b), rtol=1e-4)


@pytest.fixture
def own_cache_root(tmp_path, monkeypatch):
    """An empty ORCHID_JAX_CACHE for CLI runs; JAX's compilation-cache setting restored."""
    old = jax.config.jax_compilation_cache_dir
    monkeypatch.setenv("ORCHID_JAX_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv(program_store.ENV_VAR, raising=False)
    yield tmp_path
    jax.config.update("jax_compilation_cache_dir", old)
    compilation_cache.reset_cache()  # in case the CLI initialised JAX's cache in tmp_path


def test_cli_warm_run_loads_all_programs_and_writes_the_same_metrics(own_cache_root):
    tiny = ["--env", "fast", "--steps", "64", "--num-envs", "8", "--window", "4",
            "--eval-episodes", "2", "--seeds", "2", "--progress-every", "2"]
    outs = [own_cache_root / "cold", own_cache_root / "warm"]
    logs = []
    for out in outs:
        code, stdout, stderr = run_cli([*tiny, "--out", str(out)])
        assert code == 0, stderr
        logs.append(stdout)
    assert "loaded 3 programs from the program cache" not in logs[0]
    assert "loaded 3 programs from the program cache" in logs[1]
    assert (outs[1] / "metrics.csv").read_bytes() == (outs[0] / "metrics.csv").read_bytes()
    assert len(list(csv.reader((outs[1] / "metrics.csv").open()))) == 1 + 2 * 2


def test_a_jax_without_the_private_trace_context_turns_the_cache_off(monkeypatch, capsys):
    monkeypatch.setattr(program_store, "_trace_context", None)
    monkeypatch.setattr(program_store, "_off", [])
    monkeypatch.delenv(program_store.ENV_VAR, raising=False)
    assert not program_store.enabled() and not program_store.enabled()
    err = capsys.readouterr().err
    assert err.count("the program cache is off") == 1
    assert "jax._src.config.trace_context" in err and "\n" not in err.strip()


def test_a_compiled_program_without_its_unloaded_executable_turns_the_cache_off(
        monkeypatch, capsys):
    monkeypatch.setattr(program_store, "_off", [])
    monkeypatch.delenv(program_store.ENV_VAR, raising=False)
    compiled = jax.jit(lambda x: x + 1).lower(jax.ShapeDtypeStruct((2,), np.float32)).compile()

    class Without:  # the executable as a JAX without the private attribute would have it
        pass

    monkeypatch.setattr(compiled, "_executable", Without())
    assert program_store.store("k" * 64, compiled, None, "test program") is False
    assert not program_store.enabled()
    err = capsys.readouterr().err
    assert err.count("the program cache is off") == 1 and "_unloaded_executable" in err
