"""Where the search baselines keep their Optuna studies, and what Optuna does not do there.

Two kinds of storage:

* the default, a journal file ``<out>/study.journal`` (Optuna's ``JournalStorage``) for
  workers on one machine. Optuna's journal has no heartbeat, so liveness is ours: every
  asked trial records its worker (host, pid, process start time, token), and a running
  trial whose worker process is gone is failed and queued again (:meth:`Storage.reclaim`).
* any Optuna database URL (``--storage``, PostgreSQL first), for workers on one or many
  machines: Optuna's ``RDBStorage`` with its heartbeat, and
  ``RetryHeartbeatStaleTrialCallback`` queues a stale trial again. Optuna records heartbeats only
  inside ``Study.optimize``; the search uses ask/tell, so :meth:`Storage.beating` records
  them for the trials being trained.

Either way a lost trial is failed (``outcome=abandoned``) and queued again exactly once per
loss, as a WAITING trial that the next ``ask`` takes, with its original's number
(:func:`key_number`, which picks the training key). What the retry trains depends on the
instant the worker died, and the promise is:

* **killed after its design was sampled** (``ask`` had returned and :meth:`Storage.asked`
  marked the trial ``DESIGN_RECORDED``: the normal case, a worker dying while it trains):
  the retry re-runs the same design with the same key, exactly what the lost trial would
  have trained (Optuna copies the parameters into the retry).
* **killed before its design was sampled** (inside Optuna's ``ask``: the trial exists,
  RUNNING, but none or only some of its parameters are written): there is no design to
  re-run, so the retry gets none, and the sampler draws a whole fresh design when the retry
  is asked (with the original's key number). Optuna's own retry would copy a partial
  design and sample only the missing parameters, a mix no sampler proposed; the retry
  callback here (:func:`_retry`) drops the parameters of an unmarked trial instead.

Either way the study ends with exactly its budget of complete trials.

What Optuna cannot do at all is ask a *budget* atomically: two workers that count the
finished trials and ask at the same moment would ask too many. Asking is serialised by
:meth:`Storage.lock`: a file lock for the journal and SQLite, a PostgreSQL advisory lock
(released by the server when its holder dies) for PostgreSQL.

A password in a URL never leaves this module: :attr:`Storage.label` and :func:`redact`
hide it, and errors that name the URL are re-raised with it hidden.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import datetime
import fcntl
import hashlib
import os
import pathlib
import socket
import threading
import uuid
import warnings
from typing import Optional

import optuna
import sqlalchemy
from optuna.storages import JournalStorage, RDBStorage, RetryHeartbeatStaleTrialCallback
from optuna.storages._rdb import models
from optuna.storages.journal import JournalFileBackend
from optuna.trial import TrialState

from orchid_jax.errors import SettingError

STORAGE_FILE = "study.journal"
LOCK_FILE = ".study.lock"
#: seconds between heartbeats of a trial being trained (database storage), and seconds
#: without one after which a running trial counts as lost (Optuna's grace period).
HEARTBEAT_S = 10
GRACE_FACTOR = 3
#: what a lost trial is failed with (``outcome`` user attribute) where it can be set.
ABANDONED = "abandoned"
#: system attribute of a trial whose design was completely sampled and written (set by
#: :meth:`Storage.asked` once Optuna's ``ask`` has returned); a lost trial without it is
#: retried with a freshly sampled design.
DESIGN_RECORDED = "orchid_jax:design_recorded"

def redact(url: str) -> str:
    """``url`` with its password (if any) replaced by ``***``."""
    try:
        parsed = sqlalchemy.engine.make_url(url)
    except Exception:
        return "<storage URL>"
    return parsed.render_as_string(hide_password=True) if parsed.password else url


def key_number(trial) -> int:
    """The number whose training key a trial uses: a retry uses its original's."""
    attrs = getattr(trial, "system_attrs", None)
    if attrs is None:  # a live Trial: read its record
        attrs = trial.study._storage.get_trial_system_attrs(trial._trial_id)
    return int(attrs.get("failed_trial", trial.number))


def _process_start(pid: int) -> Optional[str]:
    try:
        stat = pathlib.Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rsplit(")", 1)[1].split()[19]


@dataclasses.dataclass(frozen=True)
class Worker:
    """This process as recorded on the trials it asks."""

    host: str
    pid: int
    start: Optional[str]
    token: str

    @classmethod
    def me(cls) -> "Worker":
        pid = os.getpid()
        return cls(socket.gethostname(), pid, _process_start(pid), uuid.uuid4().hex[:12])

    def attr(self) -> dict:
        return dataclasses.asdict(self)

    def alive(self, w: Optional[dict]) -> bool:
        """Whether the worker recorded in ``w`` may still be running (by pid, same host)."""
        if not w:
            return False
        if w.get("token") == self.token:
            return True
        if w.get("host") != self.host:
            return True  # cannot tell from here: leave its trials alone
        try:
            os.kill(int(w["pid"]), 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            pass
        start = _process_start(int(w["pid"]))
        return w.get("start") is None or start is None or start == w["start"]


@contextlib.contextmanager
def _file_lock(path: pathlib.Path):
    with open(path, "a+") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


class Storage:
    """The storage of one baseline run and the worker using it.

    Args:
      out: the run directory (holds the journal file and its lock).
      url: an Optuna database URL, or None for the journal file in ``out``.
      heartbeat_s: seconds between heartbeats (database storage); a trial without one for
        ``GRACE_FACTOR`` times as long is failed and retried.
    """

    def __init__(self, out, url: Optional[str] = None, heartbeat_s: int = HEARTBEAT_S):
        self.out = pathlib.Path(out)
        self.url = url
        self.me = Worker.me()
        self.heartbeat_s = int(heartbeat_s)
        self.label = STORAGE_FILE if url is None else redact(url)
        if url is None:
            self.optuna = JournalStorage(JournalFileBackend(str(self.out / STORAGE_FILE)))
            return

        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self.optuna = RDBStorage(
                    url, heartbeat_interval=self.heartbeat_s,
                    grace_period=GRACE_FACTOR * self.heartbeat_s,
                    heartbeat_stale_trial_callback=_retry(),
                    engine_kwargs={"pool_pre_ping": True})
        except Exception as e:
            raise SettingError("{storage} {label}: cannot open the database ({why})",
                               label=self.label, why=self.hide(_first_line(e))) from None

    @property
    def is_database(self) -> bool:
        return self.url is not None

    def hide(self, text: str) -> str:
        """``text`` with this storage's password hidden."""
        if self.url is None:
            return text
        pw = sqlalchemy.engine.make_url(self.url).password
        return text.replace(self.url, self.label).replace(pw, "***") if pw else text

    # -- what Optuna does not do ----------------------------------------------------------

    @contextlib.contextmanager
    def lock(self, name: str = "ask"):
        """Serialise asking (and finishing) among the workers of this storage."""
        if self.url is None:
            with _file_lock(self.out / LOCK_FILE):
                yield
            return
        url = sqlalchemy.engine.make_url(self.url)
        if url.get_backend_name() == "sqlite" and url.database not in (None, "", ":memory:"):
            with _file_lock(pathlib.Path(url.database + ".lock")):
                yield
        elif url.get_backend_name() == "postgresql":
            key = int.from_bytes(hashlib.sha256(f"orchid_jax:{name}".encode()).digest()[:8],
                                 "big", signed=True)
            with self.optuna.engine.connect() as conn:
                conn.execute(sqlalchemy.text("SELECT pg_advisory_lock(:k)"), {"k": key})
                try:
                    yield
                finally:
                    conn.execute(sqlalchemy.text("SELECT pg_advisory_unlock(:k)"), {"k": key})
        else:  # other databases: no lock; at the very end a budget may be overshot
            yield

    def reclaim(self, study) -> None:
        """Fail the running trials of dead workers and queue them again (lock held)."""
        if self.is_database:
            self._adopt_silent(study)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                optuna.storages.fail_stale_trials(study)
            return
        retry = _retry()
        for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
            if self.me.alive(t.user_attrs.get("worker")):
                continue
            study._storage.set_trial_user_attr(t._trial_id, "outcome", ABANDONED)
            study.tell(t.number, state=TrialState.FAIL)
            retry(study, study._storage.get_trial(t._trial_id))

    def _adopt_silent(self, study) -> None:
        """Give a first heartbeat to running trials that never had one and started a grace
        period ago: their worker died between Optuna's ask and its first heartbeat, and
        Optuna never fails a trial without one. After another grace period they are stale."""

        grace = datetime.timedelta(seconds=GRACE_FACTOR * self.heartbeat_s)
        old = [t._trial_id for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
               if t.datetime_start is not None and datetime.datetime.now() - t.datetime_start
               > grace]
        if not old:
            return
        session = self.optuna.scoped_session()
        try:
            beating = {h.trial_id for h in session.query(models.TrialHeartbeatModel).filter(
                models.TrialHeartbeatModel.trial_id.in_(old))}
        finally:
            session.close()
        for trial_id in set(old) - beating:
            self.optuna.record_heartbeat(trial_id)

    def asked(self, trials) -> None:
        """Mark freshly asked trials ``DESIGN_RECORDED`` (their design is complete: a retry
        re-runs it) and record their first heartbeat (lock still held)."""
        for t in trials:
            t.storage.set_trial_system_attr(t._trial_id, DESIGN_RECORDED, True)
            if self.is_database:
                self.optuna.record_heartbeat(t._trial_id)

    @contextlib.contextmanager
    def beating(self, trials):
        """Heartbeats for ``trials`` every ``heartbeat_s`` while the block runs."""
        if not self.is_database or not trials:
            yield
            return
        stop = threading.Event()

        def beat():
            while not stop.wait(self.heartbeat_s):
                for t in trials:
                    try:
                        self.optuna.record_heartbeat(t._trial_id)
                    except Exception:  # a lost connection: the trial goes stale, is retried
                        pass

        thread = threading.Thread(target=beat, daemon=True)
        thread.start()
        try:
            yield
        finally:
            stop.set()
            thread.join()

    def wait_for_others(self) -> Optional[float]:
        """Seconds to wait before looking again at trials other workers are running: None
        for the journal (its liveness check is immediate; the last worker finishes)."""
        return self.heartbeat_s if self.is_database else None


def _retry():
    """The callback that queues a lost trial again (WAITING): Optuna's, which copies the
    trial's parameters, except that a trial not marked ``DESIGN_RECORDED`` (its worker died
    inside ``ask``) is queued without parameters, so that its retry samples a whole design."""

    class Retry(RetryHeartbeatStaleTrialCallback):
        def __call__(self, study, trial) -> None:
            if not trial.system_attrs.get(DESIGN_RECORDED):
                trial = copy.deepcopy(trial)
                trial.params, trial.distributions = {}, {}
            super().__call__(study, trial)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return Retry(max_retry=None)


def _first_line(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return text[0] if text else type(e).__name__
