"""``python tests/_killpoint.py INSTANT ARGS...``: ``python -m orchid_jax.train ARGS...`` that
SIGKILLs itself at a chosen instant of a search worker, deterministically (no timing):

* ``before-sampling``: inside Optuna's ``ask``, when the first trial exists (RUNNING) and
  the sampler is asked for its first parameter (``RandomSampler.sample_independent``: the
  tests use ``--method random``);
* ``after-sampling``: when the asked trials (design sampled, marked, first heartbeat
  recorded) are about to train (``Storage.beating`` is entered).
"""

from __future__ import annotations

import contextlib
import os
import runpy
import signal
import sys


def _die(*args, **kwargs):
    sys.stdout.flush()
    os.kill(os.getpid(), signal.SIGKILL)


def main() -> None:
    instant, argv = sys.argv[1], sys.argv[2:]
    if instant == "before-sampling":
        from optuna.samplers import RandomSampler

        RandomSampler.sample_independent = _die
    elif instant == "after-sampling":
        from orchid_jax.search import study_store

        @contextlib.contextmanager
        def beating(self, trials):
            _die()
            yield

        study_store.Storage.beating = beating
    else:
        raise SystemExit(f"unknown instant {instant!r}")
    sys.argv = ["orchid_jax.train", *argv]
    runpy.run_module("orchid_jax.train", run_name="__main__", alter_sys=True)


if __name__ == "__main__":
    main()
