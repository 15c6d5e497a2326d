"""Fingerprint of training, search, resume, gradient check and render rollout results.

Prints one JSON object of SHA-256 hashes (first 16 hex digits). Two versions of the package
that give the same object compute bitwise the same numbers for these commands; timings,
argv and paths are left out of the hashes. It uses only entry points that exist before and
after the layout step of issue 22 (``orchid_jax.train``, the CLI's ``main`` functions):

    PYTHONPATH=src python benchmarks/layout_fingerprint.py > /tmp/new.json

Cheap on purpose (a few updates of a few environments); about 2-3 minutes on 2 CPU cores.
"""

from __future__ import annotations

import csv
import hashlib
import importlib
import io
import json
import os
import pathlib
import re
import shutil
import sys
import tempfile

# Compile afresh: a program cached by another version must not stand in for this one's.
os.environ["ORCHID_JAX_PROGRAM_CACHE"] = "0"
# JAX's own compilation cache: a fresh one unless given (a rerun of the same tree may reuse
# its earlier cache: an executable loaded from it computes what a fresh compile does)
os.environ.setdefault("ORCHID_JAX_CACHE", tempfile.mkdtemp(prefix="fingerprint-cache-"))

import jax  # noqa: E402
import numpy as np  # noqa: E402
from flax import serialization  # noqa: E402

import orchid_jax  # noqa: E402
from orchid_jax.train import TrainConfig, make_train  # noqa: E402

VOLATILE = re.compile(r"wall|time|seconds|argv|_s$|compile|host|date|pid|path|storage|out$")
# text that differs between two runs of one tree: a trial's worker token and end time, the
# gradient check's label (it names the run directory)
VOLATILE_TEXT = ("batch", "complete", "policy")


def _digest(b: bytes) -> str:
    return hashlib.sha256(b).hexdigest()[:16]


def _tree_bytes(tree) -> bytes:
    leaves, treedef = jax.tree_util.tree_flatten_with_path(tree)
    buf = io.BytesIO()
    for path, leaf in leaves:
        key = jax.tree_util.keystr(path)
        if VOLATILE.search(key.lower()):
            continue
        buf.write(key.encode())
        if isinstance(leaf, (str, bytes)):
            buf.write(leaf.encode() if isinstance(leaf, str) else leaf)
        elif leaf is None:
            buf.write(b"None")
        else:
            a = np.asarray(leaf)
            buf.write(str(a.dtype).encode() + str(a.shape).encode())
            buf.write(np.ascontiguousarray(a).tobytes())
    return buf.getvalue()


def _clean(obj):
    """A JSON object without its volatile keys."""
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items() if not VOLATILE.search(k.lower())
                and not (k in VOLATILE_TEXT and isinstance(v, str))}
    if isinstance(obj, list):
        return [_clean(v) for v in obj]
    return obj


def _file_hash(path: pathlib.Path) -> str:
    if path.suffix == ".json":
        return _digest(json.dumps(_clean(json.loads(path.read_text())), sort_keys=True).encode())
    if path.suffix == ".csv":
        rows = list(csv.reader(io.StringIO(path.read_text())))
        keep = [i for i, h in enumerate(rows[0]) if not VOLATILE.search(h.lower())
                and h not in VOLATILE_TEXT]
        return _digest("\n".join(",".join(r[i] for i in keep) for r in rows).encode())
    if path.suffix == ".msgpack":
        return _digest(_tree_bytes(serialization.msgpack_restore(path.read_bytes())))
    return _digest(path.read_bytes())


def run_dir_hashes(out: pathlib.Path) -> dict:
    skip = {"study.journal", "config.json"}
    return {p.name: _file_hash(p) for p in sorted(out.iterdir())
            if p.is_file() and p.name not in skip and p.suffix in (".json", ".csv", ".msgpack",
                                                                    ".xml")}


def _cli(module_names, func, argv, code=0):
    for name in module_names:
        try:
            mod = importlib.import_module(name)
        except ImportError:
            continue
        if hasattr(mod, func):
            break
    else:
        raise ImportError(f"no {func} in {module_names}")
    try:
        getattr(mod, func)(argv)
    except SystemExit as e:
        if (e.code or 0) != code:
            raise RuntimeError(f"{func}({argv}) exited {e.code}") from None


def train_cli(argv, code=0):
    _cli(["orchid_jax.cli.train", "orchid_jax.cli"], "main", argv, code)


def interrupted_after(saves: int):
    """Patch the checkpoint writer so the run stops (Ctrl-C) after ``saves`` checkpoints."""
    try:
        from orchid_jax.runs import checkpoint        # after the layout step
    except ImportError:
        from orchid_jax import checkpoint
    original, count = checkpoint.save, [0]

    def save(*a, **k):
        original(*a, **k)
        count[0] += 1
        if count[0] == saves:
            raise KeyboardInterrupt

    checkpoint.save = save
    return lambda: setattr(checkpoint, "save", original)


def gradcheck_cli(argv):
    try:
        importlib.import_module("orchid_jax.cli.gradcheck")  # after the layout step
        _cli(["orchid_jax.cli.gradcheck"], "main", argv)
    except ImportError:
        _cli(["orchid_jax.cli.train", "orchid_jax.cli"], "gradcheck_main", argv)


def trained(env: str, controller: str) -> str:
    cfg = TrainConfig.for_env(env, controller, num_envs=4, window=4, total_steps=4 * 4 * 3,
                              eval_episodes=2)
    res = jax.jit(make_train(cfg))(jax.random.PRNGKey(0))
    return _digest(_tree_bytes(dict(params=res.params, design=res.design,
                                    metrics=res.metrics, eval=res.eval_returns)))


def render_rollout(run: pathlib.Path) -> str:
    """qpos of the render rollout of seed 0 of a run (the function render's video draws)."""
    from orchid_jax.train import Trainer
    try:
        from orchid_jax.runs.checkpoint import load_run  # after the layout step
    except ImportError:
        from orchid_jax.gradcheck import load_run
    try:
        from orchid_jax.viz.render import _rollout_qpos  # after the layout step
    except ImportError:
        from orchid_jax.render import _rollout_qpos
    cfg, params, _ = load_run(run, 0)
    return _digest(np.asarray(_rollout_qpos(Trainer(cfg), params,
                                           jax.random.PRNGKey(3))).tobytes())


def main() -> int:
    out = {}
    for env in orchid_jax.list_envs():
        for c in orchid_jax.envs.env_class(env).controllers:
            out[f"train/{env}/{c}"] = trained(env, c)
    # one fixed place: paths appear in the files (the gradient check's label, say)
    tmp = pathlib.Path(os.environ.get("FINGERPRINT_DIR", "/tmp/orchid-layout-fingerprint"))
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    common = ["--env", "fast", "--num-envs", "4", "--window", "4", "--eval-episodes", "2",
              "--quiet"]
    full, part = tmp / "full", tmp / "part"
    run = [*common, "--steps", "96", "--seeds", "2", "--progress-every", "3"]
    train_cli([*run, "--out", str(full)])
    out["cli/orchid"] = run_dir_hashes(full)
    undo = interrupted_after(2)  # 6 updates in chunks of 2: stopped after update 4
    train_cli([*run, "--out", str(part)], code=130)
    undo()
    train_cli(["--resume", str(part), "--quiet"])
    out["cli/resume"] = run_dir_hashes(part)
    for method in ("cmaes", "random"):
        d = tmp / method
        train_cli([*common, "--method", method, "--steps", "32", "--population", "2",
                   "--generations", "2", "--refit-steps", "32", "--out", str(d)])
        out[f"cli/{method}"] = run_dir_hashes(d)
    gc = tmp / "gc"
    gradcheck_cli(["--run", str(full), "--episodes", "4", "--batch", "4", "--windows", "4",
                   "--horizon", "16", "--bootstrap", "20", "--out", str(gc), "--quiet"])
    out["gradcheck"] = run_dir_hashes(gc)
    out["render/qpos"] = render_rollout(full)
    print(json.dumps(out, indent=1, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
