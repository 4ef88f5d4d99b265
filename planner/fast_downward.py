"""Fast Downward (lama-first) with the Python start-up paid once, not per call.

unified-planning's Fast Downward engine runs FD's driver script per call, which starts a
Python interpreter for the driver and another for the translator: about 0.2 s before
any planning happens, against a few tens of milliseconds of real work on the verifier's
small problems. Here a small pool of persistent worker processes imports the
translator once; a call translates in-process in a worker and runs only the C++ search
binary as a subprocess, with the same search configuration as the driver's `lama-first`
alias, so verdicts match the driver's.

Why processes and not threads: the translator keeps module-level state (options,
counters) and is pure Python, so it neither runs in parallel in threads nor can be
interrupted safely from outside; a worker that runs away can simply be killed. Workers
are started with the "spawn" method, which is safe when the parent has threads (the
verifier calls `solve` from several threads at once).

Time limits are enforced three times over: a SIGALRM timer in the worker interrupts the
translator, the search subprocess gets the remaining time as its subprocess time-out
(its process group is killed when it runs over), and the calling thread stops waiting
after the limit plus a grace period, kills the worker and starts a fresh one.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import functools
import gc
import importlib
import importlib.resources
import importlib.util
import io
import math
import multiprocessing
import os
import queue
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import weakref
from collections.abc import Iterator
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from planner.atoms import GroundAction
from planner.problem import PlanningProblem
from planner.solver import SolveResult, SolveStatus

ENGINE = "fast-downward"
DEFAULT_MEMORY_LIMIT_BYTES = 2 * 1024**3
DEFAULT_GRACE_S = 2.0
STARTUP_TIMEOUT_S = 60.0
"""How long a call waits for a fresh worker to import the translator before giving up."""

_DRIVER_MODULE = "_tgpo_fd_driver"
_driver_lock = threading.Lock()
_BINARY = "downward/builds/release/bin/downward"

# Exit codes of Fast Downward's search component, as in driver/returncodes.py.
_PLAN_FOUND = (0, 1, 2, 3)
_EXIT_CODE_NAMES = {
    10: "translate unsolvable",
    11: "search unsolvable",
    12: "search unsolved incomplete",
    13: "search unsolvable within bound",
    20: "translate out of memory",
    21: "translate out of time",
    22: "search out of memory",
    23: "search out of time",
    24: "search out of memory and time",
    30: "translate critical error",
    31: "translate input error",
    32: "search critical error",
    33: "search input error",
    34: "search unsupported",
    35: "driver critical error",
    36: "driver input error",
    37: "driver unsupported",
}


# ---------------------------------------------------------------------------------- locating FD


@functools.lru_cache(maxsize=1)
def _package_root() -> Path:
    """The installed `up_fast_downward` package directory, found without executing its `__init__`.

    `importlib.resources.files("up_fast_downward")` would import the package, and its
    `__init__` imports unified_planning (about a second, in the parent and again in every
    worker start); giving `files` an unexecuted module built from the package's spec
    resolves the same resources without that.
    """
    spec = importlib.util.find_spec("up_fast_downward")
    if spec is None or spec.submodule_search_locations is None:
        raise FileNotFoundError("the up-fast-downward package is not installed")
    resource_root = importlib.resources.files(importlib.util.module_from_spec(spec))
    # The package ships an executable and a driver directory, so it must be installed
    # unpacked; as_file yields the real location for such an install.
    with importlib.resources.as_file(resource_root) as path:
        return Path(path)


def downward_binary() -> Path:
    """The search binary shipped with up-fast-downward."""
    path = _package_root() / _BINARY
    if not path.is_file():
        raise FileNotFoundError(f"Fast Downward search binary not found at {path}")
    return path


@functools.cache
def alias_search_options(alias: str = "lama-first") -> tuple[str, ...]:
    """The search options of one of the FD driver's aliases, read from the installed driver.

    Reading them from the driver (rather than copying the string) keeps the configuration
    identical to what UP's engine runs for the same FD build.
    """
    with _driver_lock:
        if _DRIVER_MODULE not in sys.modules:
            _load_driver_package()
    aliases = importlib.import_module(f"{_DRIVER_MODULE}.aliases")
    if alias not in aliases.ALIASES:
        raise KeyError(f"unknown Fast Downward alias {alias!r}")
    return tuple(aliases.ALIASES[alias])


def _load_driver_package() -> None:
    """Import the FD driver package under a private name (its modules use relative imports)."""
    driver_dir = _package_root() / "downward" / "driver"
    spec = importlib.util.spec_from_file_location(
        _DRIVER_MODULE, driver_dir / "__init__.py", submodule_search_locations=[str(driver_dir)])
    if spec is None or spec.loader is None:
        raise FileNotFoundError(f"Fast Downward driver not found in {driver_dir}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[_DRIVER_MODULE] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[_DRIVER_MODULE]
        raise


def lama_first_search() -> str:
    """The `--search` argument of the driver's lama-first alias."""
    options = alias_search_options("lama-first")
    assert options[0] == "--search" and len(options) == 2, options
    return options[1]


# ---------------------------------------------------------------------------------- worker side
# Everything below up to the parent side runs inside a worker process.

_Reply = tuple[str, tuple[GroundAction, ...], str]
"""What a worker sends back: (SolveStatus value, plan, reason)."""

_current_search: subprocess.Popen[bytes] | None = None
_alarm_armed = False
_PR_SET_PDEATHSIG = 1


class _Deadline(BaseException):
    """Raised by the SIGALRM handler; a BaseException so the translator cannot swallow it."""


class _TrivialTask(BaseException):
    """The translator decided the task without search (unreachable goal or goal already true)."""

    def __init__(self, solvable: bool, message: str) -> None:
        super().__init__(message)
        self.solvable = solvable
        self.message = message


def _on_alarm(signum: int, frame: Any) -> None:
    if _alarm_armed:
        raise _Deadline


def _on_sigterm(signum: int, frame: Any) -> None:
    """Stop at once, but reap a running search first so that it does not outlive the worker."""
    proc = _current_search
    if proc is not None and proc.returncode is None:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(proc.pid, signal.SIGKILL)
        with contextlib.suppress(ChildProcessError, OSError):
            os.waitpid(proc.pid, 0)
    os._exit(0)


@functools.lru_cache(maxsize=1)
def _libc() -> Any:
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(None, use_errno=True)
    except OSError:
        return None


def _prepare_search_child(memory_limit_bytes: int, worker_pid: int) -> None:
    """Runs in the forked search process before exec (the worker has no threads, so this is safe).

    PDEATHSIG kills the search if the worker dies without reaping it (SIGKILL, crash);
    the getppid check closes the race where the worker died before prctl ran.
    """
    libc = _libc()
    if libc is not None:
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != worker_pid:
        os._exit(70)
    if memory_limit_bytes > 0:
        resource.setrlimit(resource.RLIMIT_AS, (memory_limit_bytes, memory_limit_bytes))


class _Translator:
    """FD's translator, imported once per worker and run in-process."""

    def __init__(self) -> None:
        from fast_downward.translate import main, normalize, options, pddl_parser

        self._main = main
        self._normalize = normalize
        self._pddl_parser = pddl_parser
        # Options only carry the input file names (which we pass explicitly) and the
        # translator's defaults, which are what the driver uses for lama-first.
        options.set_options(["domain.pddl", "problem.pddl"])

        # The translator answers tasks it decides itself (no relaxed plan, goal violating a
        # mutex, empty goal) by building a trivial SAS task for the search; reporting them
        # directly saves the search run and keeps the translator's own reason.
        def unsolvable(message: str) -> Any:
            raise _TrivialTask(False, message)

        def solvable(message: str) -> Any:
            raise _TrivialTask(True, message)

        main.unsolvable_sas_task = unsolvable
        main.solvable_sas_task = solvable

    def translate(self, domain_path: str, problem_path: str, sas_path: str) -> None:
        task = self._pddl_parser.open(domain_filename=domain_path, problem_filename=problem_path)
        self._normalize.normalize(task)
        sas_task = self._main.pddl_to_sas(task)
        with open(sas_path, "w") as out:
            sas_task.output(out)


def _worker_main(conn: Connection, work_dir: str, downward: str) -> None:
    """Serve solve requests until the parent sends None or goes away."""
    # Own session: a Ctrl-C in the parent's terminal does not reach the workers (the
    # parent closes them), and the parent can kill the worker's whole group.
    with contextlib.suppress(OSError):
        os.setsid()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _on_sigterm)
    signal.signal(signal.SIGALRM, _on_alarm)
    translator = _Translator()
    _libc()
    # The translator allocates many short-lived objects; collecting cycles while the
    # worker is idle (after answering) instead of during a call keeps collections off
    # the caller's clock. Freezing moves the imported modules out of the collector's way.
    gc.collect()
    gc.freeze()
    conn.send(("ready", os.getpid()))
    while True:
        try:
            request = conn.recv()
        except (EOFError, OSError):
            break
        if request is None:
            break
        gc.disable()
        try:
            reply = _serve(translator, downward, work_dir, *request)
        finally:
            gc.enable()
        try:
            conn.send(reply)
        except OSError:
            break
        gc.collect()
    # Normally the parent removes this directory; this covers a parent that died.
    shutil.rmtree(work_dir, ignore_errors=True)


def _serve(translator: _Translator, downward: str, work_dir: str, domain_text: str, problem_text: str,
           time_limit_s: float, memory_limit_bytes: int, search_options: tuple[str, ...]) -> _Reply:
    """One call in a fresh directory under the worker's directory, removed afterwards."""
    deadline = time.monotonic() + time_limit_s
    call_dir = None
    try:
        call_dir = tempfile.mkdtemp(prefix="call-", dir=work_dir)
        domain_path = os.path.join(call_dir, "domain.pddl")
        problem_path = os.path.join(call_dir, "problem.pddl")
        sas_path = os.path.join(call_dir, "output.sas")
        with open(domain_path, "w") as f:
            f.write(domain_text)
        with open(problem_path, "w") as f:
            f.write(problem_text)
        with _translator_memory_cap(memory_limit_bytes):
            decided = _translate(translator, domain_path, problem_path, sas_path, deadline, time_limit_s,
                                 call_dir)
        if decided is not None:
            return decided
        return _search(downward, search_options, call_dir, sas_path, deadline, time_limit_s,
                       memory_limit_bytes)
    except BaseException as exc:  # a worker must answer whatever happens
        return SolveStatus.ERROR.value, (), f"worker: {type(exc).__name__}: {exc}"
    finally:
        if call_dir is not None:
            shutil.rmtree(call_dir, ignore_errors=True)


def _address_space_bytes() -> int | None:
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return None


@contextlib.contextmanager
def _translator_memory_cap(memory_limit_bytes: int) -> Iterator[None]:
    """Let the translator grow the worker by at most `memory_limit_bytes` (soft RLIMIT_AS).

    The translator's memory grows steeply with the number of objects in this domain; an
    uncapped worker could take the machine down with it, a capped one gets a MemoryError,
    which becomes an ERROR result. The cap is lifted again before the search starts.
    """
    current = _address_space_bytes() if memory_limit_bytes > 0 else None
    if current is None:
        yield
        return
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    cap = current + memory_limit_bytes
    if hard != resource.RLIM_INFINITY:
        cap = min(cap, hard)
    resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def _remaining(deadline: float) -> float:
    return deadline - time.monotonic()


def _translate(translator: _Translator, domain_path: str, problem_path: str, sas_path: str,
               deadline: float, time_limit_s: float, call_dir: str) -> _Reply | None:
    """Run the translator under the time limit; a reply if that already decides the call."""
    global _alarm_armed
    timed = math.isfinite(deadline)
    if timed and _remaining(deadline) <= 0:
        return SolveStatus.TIMEOUT.value, (), f"time limit of {time_limit_s:g} s reached before translation"
    log = io.StringIO()
    try:
        if timed:
            _alarm_armed = True
            signal.setitimer(signal.ITIMER_REAL, max(_remaining(deadline), 1e-6))
        try:
            with contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
                translator.translate(domain_path, problem_path, sas_path)
        finally:
            _alarm_armed = False
            signal.setitimer(signal.ITIMER_REAL, 0)
    except _Deadline:
        return SolveStatus.TIMEOUT.value, (), f"translator exceeded the time limit of {time_limit_s:g} s"
    except _TrivialTask as decided:
        if decided.solvable:
            return SolveStatus.SOLVED.value, (), ""
        return SolveStatus.UNSOLVABLE.value, (), f"translator: {decided.message}"
    except MemoryError:
        return SolveStatus.ERROR.value, (), "translator ran out of memory"
    except (Exception, SystemExit) as exc:
        message = str(exc).replace(call_dir + os.sep, "")
        if not message:  # e.g. a failed assertion: the translator's last output says more
            message = f"{type(exc).__name__} after: {_log_tail(log.getvalue(), 3)}"
        return SolveStatus.ERROR.value, (), f"translator: {message}"
    return None


def _search(downward: str, search_options: tuple[str, ...], call_dir: str, sas_path: str,
            deadline: float, time_limit_s: float, memory_limit_bytes: int) -> _Reply:
    """Run the search binary on output.sas with the remaining time, as the driver would."""
    global _current_search
    timeout = _remaining(deadline) if math.isfinite(deadline) else None
    if timeout is not None and timeout <= 0:
        return SolveStatus.TIMEOUT.value, (), f"time limit of {time_limit_s:g} s reached after translation"
    plan_path = os.path.join(call_dir, "sas_plan")
    cmd = [downward, *search_options, "--internal-plan-file", plan_path]
    with open(sas_path, "rb") as sas_in:
        proc = subprocess.Popen(
            cmd, stdin=sas_in, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, cwd=call_dir,
            start_new_session=True,
            preexec_fn=functools.partial(_prepare_search_child, memory_limit_bytes, os.getpid()))
    _current_search = proc
    try:
        try:
            out, _ = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
            return SolveStatus.TIMEOUT.value, (), f"search exceeded the time limit of {time_limit_s:g} s"
    finally:
        _current_search = None
    return _classify(proc.returncode, out.decode(errors="replace"), plan_path, memory_limit_bytes)


def _log_tail(log: str, lines: int = 8) -> str:
    kept = [line for line in log.splitlines() if line.strip()][-lines:]
    return " | ".join(kept)


def _classify(returncode: int, log: str, plan_path: str, memory_limit_bytes: int) -> _Reply:
    """Map the search's exit code to a verdict (see driver/returncodes.py)."""
    name = _EXIT_CODE_NAMES.get(returncode, "unknown exit code")
    if returncode in _PLAN_FOUND:
        plan = _read_plan(plan_path)
        if plan is not None:
            return SolveStatus.SOLVED.value, plan, ""
        return SolveStatus.ERROR.value, (), f"search exited with code {returncode} but wrote no plan"
    if returncode in (10, 11):
        return SolveStatus.UNSOLVABLE.value, (), f"search: proved unsolvable (exit code {returncode})"
    if returncode == 12:
        return (SolveStatus.UNSOLVABLE.value, (),
                "search: no plan found, search space exhausted by an incomplete search (exit code 12)")
    if returncode == 13:
        return SolveStatus.UNSOLVABLE.value, (), "search: unsolvable within the cost bound (exit code 13)"
    if returncode in (21, 23):
        return SolveStatus.TIMEOUT.value, (), f"search: {name} (exit code {returncode})"
    if returncode in (20, 22, 24):
        limit = f"{memory_limit_bytes / 2**20:.0f} MiB" if memory_limit_bytes > 0 else "none"
        return (SolveStatus.ERROR.value, (),
                f"search: {name} (exit code {returncode}, memory limit {limit})")
    if returncode < 0:
        try:
            signame = signal.Signals(-returncode).name
        except ValueError:
            signame = str(-returncode)
        if -returncode == signal.SIGXCPU:
            return SolveStatus.TIMEOUT.value, (), "search: CPU time limit (SIGXCPU)"
        return SolveStatus.ERROR.value, (), f"search killed by signal {signame}: {_log_tail(log)}"
    return SolveStatus.ERROR.value, (), f"search: {name} (exit code {returncode}): {_log_tail(log)}"


def _read_plan(plan_path: str) -> tuple[GroundAction, ...] | None:
    """The plan file's actions; FD ends it with a `; cost = ...` comment line."""
    try:
        with open(plan_path) as f:
            lines = f.read().splitlines()
    except FileNotFoundError:
        return None
    return tuple(GroundAction.parse(line) for line in lines
                 if line.strip() and not line.lstrip().startswith(";"))


# ---------------------------------------------------------------------------------- parent side


class _Worker:
    """One worker process, its pipe and its directory; used by one thread at a time."""

    def __init__(self, ctx: Any, root: str, index: int, downward: str) -> None:
        self.dir = tempfile.mkdtemp(prefix=f"worker{index}-", dir=root)
        self.conn, child_conn = ctx.Pipe()
        self.process = ctx.Process(target=_worker_main, args=(child_conn, self.dir, downward),
                                   name=f"fast-downward-worker-{index}", daemon=True)
        try:
            self.process.start()
        except BaseException:
            self.conn.close()
            shutil.rmtree(self.dir, ignore_errors=True)
            raise
        finally:
            child_conn.close()
        self._pid: int | None = self.process.pid
        self.ready = False
        self._ready_lock = threading.Lock()
        self._retire_lock = threading.Lock()
        self._retired = False

    @property
    def pid(self) -> int | None:
        return self._pid

    def wait_ready(self, timeout_s: float) -> str:
        """'' once the worker has imported the translator, else why it did not.

        Locked because `FastDownwardSolver.wait_until_ready` may wait from another thread
        than the worker's current user; once ready, only the user touches the pipe.
        """
        with self._ready_lock:
            if self.ready:
                return ""
            try:
                if not self.conn.poll(timeout_s):
                    return f"no answer within {timeout_s:g} s"
                message = self.conn.recv()
            except (EOFError, OSError):
                return f"it exited during start-up ({self.exit_description()})"
            if not (isinstance(message, tuple) and message and message[0] == "ready"):
                return f"unexpected start-up message {message!r}"
            self.ready = True
            return ""

    def exit_description(self) -> str:
        self.process.join(1.0)
        code = self.process.exitcode
        if code is None:
            return "still running"
        if code < 0:
            try:
                return f"killed by {signal.Signals(-code).name}"
            except ValueError:
                return f"killed by signal {-code}"
        return f"exit code {code}"

    def signal_stop(self) -> None:
        """Ask the worker to stop now (it kills and reaps a running search first).

        SIGCONT follows SIGTERM so that a stopped worker handles it too.
        """
        with contextlib.suppress(OSError, ValueError, AttributeError):
            if self.process.is_alive():
                self.process.terminate()
                if self.pid is not None:
                    os.kill(self.pid, signal.SIGCONT)

    def force_kill(self) -> None:
        """SIGKILL the worker unless it has been reaped already (its pid could be reused then)."""
        with self._retire_lock:
            if not self._retired:
                self._kill()

    def _kill(self) -> None:
        """SIGKILL the worker's process group (a search child dies with it via PDEATHSIG)."""
        pid = self.pid
        if pid is None:
            return
        with contextlib.suppress(ProcessLookupError, PermissionError):
            if os.getpgid(pid) == pid:
                os.killpg(pid, signal.SIGKILL)
        with contextlib.suppress(OSError, ValueError, AttributeError):
            self.process.kill()

    def retire(self, *, graceful: bool) -> None:
        """Stop the process, reap it and remove its directory; idempotent."""
        with self._retire_lock:
            if self._retired:
                return
            self._retired = True
            if graceful and self.ready:
                with contextlib.suppress(OSError, ValueError):
                    self.conn.send(None)
                self.process.join(1.0)
            if self.process.is_alive():
                self.signal_stop()
                self.process.join(0.5)
            if self.process.is_alive():  # stuck where Python cannot run its SIGTERM handler
                self._kill()
                self.process.join(5.0)
            with contextlib.suppress(OSError):
                self.conn.close()
            if not self.process.is_alive():
                with contextlib.suppress(ValueError):
                    self.process.close()
            shutil.rmtree(self.dir, ignore_errors=True)


_EMPTY_SLOT = "empty"
"""Idle-queue item: a pool slot whose worker could not be started; the next caller starts one."""
_CLOSING = "closing"
"""Idle-queue item: the solver is closed; whoever takes it puts it back for the next waiter."""

_LIVE_SOLVERS: weakref.WeakSet[FastDownwardSolver] = weakref.WeakSet()


@atexit.register
def _close_live_solvers() -> None:
    for solver in list(_LIVE_SOLVERS):
        solver.close()


class FastDownwardSolver:
    """Fast Downward with a pool of `workers` persistent worker processes.

    `solve` is thread-safe: calls take an idle worker from a queue, so with `workers=N`
    up to N calls run at once and further callers wait for a free worker (the wait does
    not count against their time limit, but is included in `SolveResult.time_s`).

    `search` is the `--search` configuration for the search binary; the default is the
    FD driver's lama-first alias. `memory_limit_bytes` caps the search binary's address
    space (RLIMIT_AS) and, as a soft RLIMIT_AS while translating, how much the translator
    may grow its worker; 0 for no cap; `solve` can override it per call. `grace_s` is how
    much longer than its time limit a call waits for a worker before killing it.

    The workers are started with multiprocessing's "spawn" method, which re-imports the
    parent's `__main__` module in each worker: scripts must guard their entry point with
    `if __name__ == "__main__":`.
    """

    name = ENGINE

    def __init__(self, workers: int = 1, search: str | None = None, *,
                 memory_limit_bytes: int = DEFAULT_MEMORY_LIMIT_BYTES, grace_s: float = DEFAULT_GRACE_S,
                 start_method: str = "spawn") -> None:
        if workers < 1:
            raise ValueError(f"workers must be at least 1, got {workers}")
        if start_method not in ("spawn", "forkserver"):
            raise ValueError("start_method must be 'spawn' or 'forkserver' (fork is unsafe with threads)")
        self._closed = True  # until fully constructed, so __del__ after a failed __init__ does nothing
        self.workers = workers
        self.search = search if search is not None else lama_first_search()
        self._search_options = ("--search", self.search)
        self.memory_limit_bytes = memory_limit_bytes
        self.grace_s = grace_s
        self._downward = str(downward_binary())
        self._ctx = multiprocessing.get_context(start_method)
        self._root = tempfile.mkdtemp(prefix="tgpo-fd-")
        self._lock = threading.Lock()
        self._all_released = threading.Condition(self._lock)
        self._idle: queue.SimpleQueue[_Worker | str] = queue.SimpleQueue()
        self._live: set[_Worker] = set()
        self._started = 0
        self._closed = False
        _LIVE_SOLVERS.add(self)
        for _ in range(workers):
            # Started now (without waiting for them) so that the first calls find them warm.
            self._idle.put(self._spawn_or_empty())

    # ------------------------------------------------------------------ public API

    @property
    def root(self) -> str:
        """Directory under which the workers create their per-call working directories."""
        return self._root

    def worker_pids(self) -> list[int]:
        """Process ids of the current workers (for diagnostics and tests)."""
        with self._lock:
            return sorted(w.pid for w in self._live if w.pid is not None)

    def wait_until_ready(self, timeout_s: float = STARTUP_TIMEOUT_S) -> bool:
        """Block until every worker has started (imported the translator), e.g. before timing.

        False if some worker did not start in time; calls would then report why.
        """
        deadline = time.monotonic() + timeout_s
        with self._lock:
            workers = list(self._live)
        return all(w.wait_ready(max(0.0, deadline - time.monotonic())) == "" for w in workers)

    def solve(self, domain_text: str, problem: PlanningProblem, time_limit_s: float, *,
              memory_limit_bytes: int | None = None) -> SolveResult:
        """Plan for `problem`; never raises for planner trouble, see `SolveResult`.

        `memory_limit_bytes` overrides the solver's search memory cap for this call.
        """
        start = time.perf_counter()

        def result(status: SolveStatus, plan: tuple[GroundAction, ...] = (), reason: str = "") -> SolveResult:
            return SolveResult(status, plan, time.perf_counter() - start, reason, ENGINE)

        try:
            problem_text = problem.to_pddl()
            limit = float(time_limit_s)
        except Exception as exc:
            return result(SolveStatus.ERROR, reason=f"bad problem or time limit: {exc}")
        if math.isnan(limit):
            return result(SolveStatus.ERROR, reason="time limit is NaN")
        memory = self.memory_limit_bytes if memory_limit_bytes is None else memory_limit_bytes
        if self._closed:
            return result(SolveStatus.ERROR, reason="solver is closed")
        item = self._idle.get()
        if item == _CLOSING:
            self._idle.put(_CLOSING)
            return result(SolveStatus.ERROR, reason="solver is closed")
        if isinstance(item, str):  # an empty slot: start its worker now
            try:
                worker = self._spawn()
            except Exception as exc:
                self._idle.put(_EMPTY_SLOT)
                return result(SolveStatus.ERROR, reason=f"cannot start a Fast Downward worker: {exc}")
        else:
            worker = item
        healthy = False
        try:
            status, plan, reason, healthy = self._call(
                worker, (domain_text, problem_text, limit, memory, self._search_options), limit)
        finally:
            self._release(worker, healthy)
        return result(status, plan, reason)

    def close(self) -> None:
        """Stop all workers and remove the working directories; idempotent and thread-safe.

        Calls in flight in other threads return ERROR ("solver is closed").
        """
        with self._lock:
            if self._closed:
                return
            self._closed = True
        _LIVE_SOLVERS.discard(self)
        # Idle workers: stop them politely. Nothing is put back after _closed is set
        # (see _release), so this drains every idle worker.
        while True:
            try:
                item = self._idle.get_nowait()
            except queue.Empty:
                break
            if isinstance(item, _Worker):
                self._forget(item)
                item.retire(graceful=True)
        self._idle.put(_CLOSING)  # wake callers waiting for a worker
        # Busy workers: make them exit; their callers see EOF, clean up and release them
        # (only the caller touches a busy worker's pipe, so the caller also retires it).
        with self._lock:
            busy = list(self._live)
        for worker in busy:
            worker.signal_stop()
        with self._lock:
            self._all_released.wait_for(lambda: not self._live, timeout=5.0)
            stragglers = list(self._live)
        for worker in stragglers:  # did not react to SIGTERM in 5 s
            worker.force_kill()
        shutil.rmtree(self._root, ignore_errors=True)

    def __enter__(self) -> FastDownwardSolver:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()

    # ------------------------------------------------------------------ internals

    def _spawn(self) -> _Worker:
        with self._lock:
            if self._closed:
                raise RuntimeError("solver is closed")
            self._started += 1
            worker = _Worker(self._ctx, self._root, self._started, self._downward)
            self._live.add(worker)
            return worker

    def _spawn_or_empty(self) -> _Worker | str:
        try:
            return self._spawn()
        except Exception:
            return _EMPTY_SLOT

    def _forget(self, worker: _Worker) -> None:
        with self._lock:
            self._live.discard(worker)
            self._all_released.notify_all()

    def _put_back(self, item: _Worker | str) -> bool:
        """Put an item on the idle queue unless the solver is closed (atomically with close)."""
        with self._lock:
            if self._closed:
                return False
            self._idle.put(item)
            return True

    def _release(self, worker: _Worker, healthy: bool) -> None:
        """Return a worker to the idle queue, or replace it when it was killed or died."""
        if healthy and self._put_back(worker):
            return
        self._forget(worker)
        worker.retire(graceful=healthy)
        if self._closed:
            return
        # Start the replacement now, so that it has imported the translator by the next call.
        replacement = self._spawn_or_empty()
        if not self._put_back(replacement) and isinstance(replacement, _Worker):
            self._forget(replacement)
            replacement.retire(graceful=False)

    def _call(self, worker: _Worker, request: tuple[Any, ...],
              time_limit_s: float) -> tuple[SolveStatus, tuple[GroundAction, ...], str, bool]:
        """Run one request on `worker`: (status, plan, reason, worker still usable)."""
        if not worker.ready:
            why = worker.wait_ready(STARTUP_TIMEOUT_S)
            if why:
                reason = self._closed_or(f"Fast Downward worker failed to start: {why}")
                return SolveStatus.ERROR, (), reason, False
        try:
            worker.conn.send(request)
        except (OSError, ValueError) as exc:
            return SolveStatus.ERROR, (), self._closed_or(f"Fast Downward worker is gone: {exc}"), False
        wait = time_limit_s + self.grace_s if math.isfinite(time_limit_s) else None
        try:
            if not worker.conn.poll(max(wait, 0.0) if wait is not None else None):
                worker.signal_stop()
                return (SolveStatus.TIMEOUT, (),
                        f"worker did not answer within the time limit of {time_limit_s:g} s plus "
                        f"{self.grace_s:g} s grace; killed it", False)
            reply = worker.conn.recv()
        except (EOFError, OSError) as exc:
            detail = str(exc) if isinstance(exc, OSError) else worker.exit_description()
            return SolveStatus.ERROR, (), self._closed_or(f"Fast Downward worker died ({detail})"), False
        status, plan, reason = reply
        return SolveStatus(status), tuple(plan), reason, True

    def _closed_or(self, reason: str) -> str:
        return "solver is closed" if self._closed else reason
