"""The sandbox of one graded submission: bubblewrap namespaces, resource limits, a clean
environment.

:func:`kernel_prefix` returns the command put in front of the kernel's own command
(``python -m ipykernel_launcher -f CONNECTION``). With bubblewrap (``bwrap``) the kernel gets

* a fresh mount, PID, IPC, UTS and network namespace (no network at all, loopback included:
  a server on the grading machine is out of reach; the kernel talks to the grader over Unix
  sockets in a folder bound into the sandbox);
* a root file system holding only the Python installation (read-only), this ``acmpc_lib``
  (read-only, without the repository around it: no solutions, no tests), the course's
  ``data/`` (read-only, at ``/course/data`` and beside the library as in the repository,
  where the URDFs of ``data/robots`` are looked up) and ``checks/`` (read-only), a private
  writable folder with only this submission (``/course/notebooks``, the kernel's cwd) and a
  size-limited ``/tmp``;
* a scrubbed environment (:func:`sandbox_env`: none of the grader's variables);
* a user id of its own when the grader runs as root (``100000 + the grading worker's pid``),
  so the process limit counts only this submission's processes and no other process of the
  machine can be signalled;
* ``--die-with-parent`` and a PID namespace: when the kernel or the grader goes, everything
  the submission started goes with it (a ``setsid`` child and an ``os.fork()`` copy included).

Without bwrap the same launcher applies the resource limits (:class:`Limits`) and the
scrubbed environment only; :func:`bwrap_problem` says why bwrap is not used.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from acmpc_lib.course.execute import ONE_THREAD

#: where the sandbox sees the course: the library, the checks, the data, the submission
LIB, CHECKS, DATA, WORK = "/course/lib", "/course/checks", "/course/data", "/course/notebooks"
#: where the sandbox sees the grader's folder of compiled step problems (read-only)
COMPILED = "/course/compiled"
#: the first user id of the kernels when the grader runs as root: kernel ``slot`` of grader
#: process ``pid`` runs as ``UID_BASE + (pid % 60000) * UID_SLOTS + slot % UID_SLOTS``, so
#: submissions graded at the same time never share a user (the process limit counts a user's
#: processes: a fork bomb must not starve its neighbour's kernel)
UID_BASE = 100_000
UID_SLOTS = 64
#: size of the sandbox's /tmp (IPython's and matplotlib's caches live there) [MiB]
TMP_MB = 256


@dataclass(frozen=True)
class Limits:
    """Resource limits of one submission's kernel (each an ``acmpc grade`` option).

    memory_mb: address space [MiB]: a chapter kernel (numpy, scipy, cvxpy, matplotlib)
    maps about 1.5 GiB, so 3 GiB leaves room for the exercises and stops a runaway
    allocation long before a 16 GiB machine with 16 kernels swaps;
    cpu_s: CPU seconds (``None``: twice the notebook's timeout, the threads of a BLAS call
    can burn more than one core-second per second, the wall-clock deadline stops the rest);
    file_mb: largest file the kernel may write [MiB] (no chapter writes more than a figure);
    processes: processes and threads of the submission's user (a kernel runs about 20
    threads; the sweeps run with ``n_jobs=1`` when graded); enforced only when the grader
    runs as root (each kernel then has a user id of its own) or inside bwrap's user
    namespace.
    """

    memory_mb: int = 3072
    cpu_s: float | None = None
    file_mb: int = 64
    processes: int = 128

    def rlimits(self, timeout: float) -> dict[str, int]:
        cpu = self.cpu_s if self.cpu_s is not None else 2 * timeout + 30
        return {"RLIMIT_AS": self.memory_mb << 20, "RLIMIT_CPU": int(cpu) + 1,
                "RLIMIT_FSIZE": self.file_mb << 20, "RLIMIT_NPROC": self.processes,
                "RLIMIT_CORE": 0}


# The launcher runs in the sandbox (or, without bwrap, as the kernel's parent) before the
# kernel: it hands the sandbox's folders to the kernel's user, sets the limits, drops root,
# and runs the kernel as its child (so os.getppid() in the kernel is the launcher, never the
# grader). Plain Python, no import of this library (the sandbox starts fast).
_LAUNCHER = r"""
import json, os, resource, signal, sys
cfg = json.loads(sys.argv[1]); cmd = sys.argv[2:]
uid = cfg.get("uid")
if uid is not None and os.getuid() == 0:
    for p in cfg["own"]:
        for dirpath, _, files in os.walk(p):
            os.chown(dirpath, uid, uid)
            for f in files:
                os.chown(os.path.join(dirpath, f), uid, uid)
for name, value in cfg["rlimits"].items():
    if name == "RLIMIT_NPROC" and uid is None and os.getuid() != 0:
        value += cfg.get("nproc_now", 0)
    soft, hard = resource.getrlimit(getattr(resource, name))
    value = value if hard == resource.RLIM_INFINITY else min(value, hard)
    resource.setrlimit(getattr(resource, name), (value, value))
if uid is not None and os.getuid() == 0:
    os.setgroups([]); os.setgid(uid); os.setuid(uid)
pid = os.fork()
if pid == 0:
    os.execv(cmd[0], cmd)
for s in (signal.SIGINT, signal.SIGTERM):
    signal.signal(s, lambda n, f: os.kill(pid, n))
while True:
    try:
        _, status = os.waitpid(pid, 0)
        break
    except InterruptedError:
        continue
sys.exit(os.waitstatus_to_exitcode(status) & 0xFF)
"""


@lru_cache(maxsize=1)
def bwrap_problem() -> str | None:
    """Why bwrap cannot sandbox the kernels here (``None``: it can): not installed, or it
    cannot create namespaces (e.g. unprivileged user namespaces switched off)."""
    exe = shutil.which("bwrap")
    if exe is None:
        return "bubblewrap (bwrap) is not installed (Debian: apt-get install bubblewrap)"
    cmd = [exe, *_system_binds(), "--unshare-pid", "--unshare-net", "--die-with-parent",
           "--proc", "/proc", "--dev", "/dev", sys.executable, "-c", "pass"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"bwrap does not run: {exc}"
    if proc.returncode != 0:
        return f"bwrap cannot create namespaces here: {proc.stderr.strip()[:200]}"
    return None


def _python_dirs() -> list[str]:
    """The folders the kernel's Python needs: installation, venv, site-packages."""
    dirs = {sys.prefix, sys.base_prefix, sys.exec_prefix,
            str(Path(sys.executable).parent), str(Path(sys.executable).resolve().parents[1])}
    dirs |= {p for p in sys.path if p and Path(p).is_dir() and "site-packages" in p}
    keep = sorted(d for d in dirs if Path(d).is_dir())
    # a folder inside another bound folder needs no bind of its own
    return [d for d in keep if not any(d != o and d.startswith(o.rstrip("/") + "/")
                                       for o in keep)]


def _system_binds() -> list[str]:
    args: list[str] = []
    for d in ("/usr", "/lib", "/lib64", "/lib32", "/bin", "/sbin"):
        if Path(d).is_symlink():
            args += ["--symlink", os.readlink(d), d]
        elif Path(d).is_dir():
            args += ["--ro-bind", d, d]
    for f in ("/etc/ld.so.cache", "/etc/ld.so.conf", "/etc/localtime", "/etc/fonts",
              "/etc/alternatives", "/etc/ssl/certs"):
        if Path(f).exists():
            args += ["--ro-bind", f, f]
    made: set[str] = set()
    for d in _python_dirs():
        if not any(d == s or d.startswith(s + "/") for s in ("/usr", "/lib", "/bin")):
            # bwrap makes missing parents 0700 like the original /root: the kernel's user
            # must be able to pass through them
            for parent in reversed(Path(d).parents[:-1]):
                if str(parent) not in made:
                    made.add(str(parent))
                    args += ["--perms", "0755", "--dir", str(parent)]
            args += ["--ro-bind", d, d]
    return args


def sandbox_env(*, pythonpath: list[str], extra: dict[str, str] | None = None
                ) -> dict[str, str]:
    """The kernel's whole environment: nothing of the grader's (no tokens, no paths, no
    ``HOME``), one thread per numerical library (kernels run side by side), and a folder of
    compiled step problems of its own (``ACMPC_COMPILED_DIR`` in the sandbox's private
    ``/tmp``: the submission's studies compile each step structure once, and it never reads
    what another submission wrote; with bwrap it also reads the grader's own folder,
    read-only, see :meth:`Sandbox.grader_compiled`)."""
    env = {"PATH": os.pathsep.join([str(Path(sys.executable).parent), "/usr/local/bin",
                                    "/usr/bin", "/bin"]),
           "HOME": "/tmp", "LANG": "C.UTF-8", "MPLCONFIGDIR": "/tmp/matplotlib",
           "ACMPC_COMPILED_DIR": "/tmp/acmpc-compiled",
           "PYTHONPATH": os.pathsep.join(pythonpath), "PYTHONDONTWRITEBYTECODE": "1",
           **ONE_THREAD, "PYDEVD_DISABLE_FILE_VALIDATION": "1"}
    env.update(extra or {})
    return env


@dataclass(frozen=True)
class Sandbox:
    """How one submission's kernel is started: inside bwrap (``use_bwrap``) or not, with
    ``limits``; ``library`` is the ``acmpc_lib`` folder, ``data`` and ``checks`` the
    course's folders (``None``: absent); ``slot``: which of the grader's concurrent
    submissions this is (its kernel's user, see :data:`UID_BASE`)."""

    limits: Limits
    use_bwrap: bool
    library: Path
    data: Path | None
    checks: Path | None
    timeout: float
    slot: int = 0

    def kernel_env(self, workdir: Path, extra: dict[str, str]) -> dict[str, str]:
        if self.use_bwrap:
            path = [LIB] + ([CHECKS] if self.checks else [])
        else:
            path = [str(self.library.parent)] + ([str(self.checks)] if self.checks else [])
        env = sandbox_env(pythonpath=path, extra=extra)
        if self.grader_compiled() is not None:
            env["ACMPC_COMPILED_READ"] = COMPILED
        if not self.use_bwrap:  # no private /tmp: the caches go into the submission's folder
            env |= {"HOME": str(workdir / ".home"), "MPLCONFIGDIR": str(workdir / ".mpl"),
                    "ACMPC_COMPILED_DIR": str(workdir / ".acmpc-compiled")}
        return env

    def grader_compiled(self) -> Path | None:
        """The grader's folder of compiled step problems
        (:func:`acmpc_lib.mpc.store.default_directory`), bound read-only at
        :data:`COMPILED` in each bwrap sandbox when it exists: a submission then reads what
        the teacher's own runs compiled instead of compiling it again, and can change none of
        it (its own new structures go to its private folder). ``None`` without bwrap (no
        read-only binds) or when there is no such folder."""
        if not self.use_bwrap:
            return None
        from acmpc_lib.mpc.store import default_directory

        folder = default_directory()
        return folder if folder is not None and folder.is_dir() else None

    def prefix(self, workdir: Path, sockets: Path, env: dict[str, str]) -> list[str]:
        """The command in front of the kernel's (see the module docstring)."""
        uid = (UID_BASE + (os.getpid() % 60_000) * UID_SLOTS + self.slot % UID_SLOTS
               if os.getuid() == 0 and self.use_bwrap else None)
        cfg = {"rlimits": self.limits.rlimits(self.timeout), "uid": uid,
               "own": [WORK if self.use_bwrap else str(workdir), str(sockets)],
               "nproc_now": _processes_of_this_user()}
        launcher = [sys.executable, "-I", "-S", "-c", _LAUNCHER, json.dumps(cfg)]
        if not self.use_bwrap:
            return launcher
        args = [shutil.which("bwrap") or "bwrap", *_system_binds(),
                "--perms", "0755", "--dir", "/course", "--perms", "0755", "--dir", LIB,
                "--ro-bind", str(self.library), f"{LIB}/acmpc_lib"]
        if self.checks:
            args += ["--ro-bind", str(self.checks), CHECKS]
        if (compiled := self.grader_compiled()) is not None:
            args += ["--ro-bind", str(compiled), COMPILED]
        if self.data:  # also beside the library, as in the repository: the robot
            # descriptions are found from it (acmpc_lib.arm.pinocchio_arm.ROBOTS_DIR)
            args += ["--ro-bind", str(self.data), DATA, "--ro-bind", str(self.data),
                     f"{LIB}/data"]
        # /tmp first: a bind under it (the sockets) must come after the tmpfs
        args += ["--size", str(TMP_MB << 20), "--perms", "1777", "--tmpfs", "/tmp",
                 "--bind", str(workdir), WORK, "--bind", str(sockets), str(sockets),
                 "--proc", "/proc",
                 "--dev", "/dev", "--unshare-pid", "--unshare-net", "--unshare-ipc",
                 "--unshare-uts", "--unshare-cgroup-try", "--die-with-parent",
                 "--new-session", "--hostname", "grading", "--clearenv", "--chdir", WORK]
        if uid is not None:  # bwrap drops root's capabilities: keep the three the launcher
            # needs to hand the folders over and become the kernel's user (gone after setuid)
            args += ["--cap-add", "CAP_CHOWN", "--cap-add", "CAP_SETUID",
                     "--cap-add", "CAP_SETGID"]
        for k, v in env.items():
            args += ["--setenv", k, v]
        return [*args, "--", *launcher]


def _processes_of_this_user() -> int:
    """Processes and threads of our user now (the non-root process limit comes on top)."""
    try:
        return sum(1 for p in Path("/proc").glob("[0-9]*/task/[0-9]*")
                   if p.stat().st_uid == os.getuid())
    except OSError:
        return 0


def platform_limits_note(use_bwrap: bool) -> str:
    """One line for the teacher: what isolates the kernels on this machine."""
    if use_bwrap:
        return "each submission runs in its own bubblewrap sandbox (no network, no view of " \
               "the course, the other submissions or the grader)"
    nproc = "" if os.getuid() != 0 else " (the process limit is not enforced for root)"
    why = bwrap_problem() or "--sandbox off"
    return (f"NOT sandboxed: {why}; only the resource limits and a scrubbed environment "
            f"apply{nproc}, students' code can read and write whatever the grader can")
