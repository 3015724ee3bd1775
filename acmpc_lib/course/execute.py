"""Run one notebook in a fresh kernel, in its own folder, with a wall-clock deadline.

Used by the grader (students' notebooks), the course website and ``acmpc figures``.
Nothing here raises for a failing notebook: the outcome is an :class:`Execution`.

Every kernel started here is stopped here, each step with a deadline: start-up
(:data:`STARTUP_TIMEOUT`: the kernel must answer within it), execution (the caller's
``timeout``) and shutdown (:data:`SHUTDOWN_TIMEOUT`, then the kernel's process group is
killed). The kernel's stdout and stderr go to ``/dev/null`` (cell output arrives over the
kernel protocol), so a kernel can never hold the pipe of a process that captures ours.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import acmpc_lib

#: seconds a new kernel gets to answer its first request
STARTUP_TIMEOUT = 60.0
#: seconds a kernel gets to exit after the notebook, before its process group is killed
SHUTDOWN_TIMEOUT = 10.0


@dataclass
class Execution:
    """Outcome of executing a notebook.

    status: ``"ok"`` (every cell ran, none raised), ``"cell errors"`` (every cell ran, some
    raised), ``"timeout"`` (the deadline hit cell ``stopped_at``), ``"kernel died"``;
    error_cells: indices of cells with an error output; detail: one line for humans;
    seconds: wall time [s]. ``nb`` holds the outputs of every cell that ran.
    """

    nb: dict
    status: str
    detail: str
    seconds: float
    error_cells: list[int]
    stopped_at: int | None = None
    kernel_pid: int | None = None


def library_root() -> Path:
    """The folder that contains this ``acmpc_lib`` (put on the kernel's ``PYTHONPATH``)."""
    return Path(acmpc_lib.__file__).resolve().parents[1]


# One thread per numerical library in a course kernel: kernels run side by side (the figures,
# the book, the grader, the test suite's workers), and on the small matrices of this course
# more threads per kernel only share the same cores. Measured on 2 cores, interleaved runs:
# chapters 6, 7 and 9 executed side by side in 18.2-19.3 s with one thread each against
# 19.8-20.0 s with OpenBLAS's default (two); one chapter alone, within the noise. A value
# already in the environment is kept.
ONE_THREAD = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}


def kernel_env(extra: dict[str, str] | None = None) -> dict[str, str]:
    """The environment of a course kernel: ours, with this library first on PYTHONPATH and
    :data:`ONE_THREAD` where the environment does not say otherwise."""
    env = {**ONE_THREAD, **os.environ}
    path = [str(library_root())] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(path))
    env.update(extra or {})
    return env


_ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")


def plain(text: str) -> str:
    """``text`` without terminal colour codes."""
    return _ANSI.sub("", text)


def error_line(output: dict) -> str:
    """``"ValueError: bad input"`` from an error output."""
    return plain(f"{output.get('ename', 'Error')}: {output.get('evalue', '')}".strip())


def execute_notebook(nb: dict, workdir: Path, *, timeout: float,
                     env: dict[str, str] | None = None, allow_errors: bool = True,
                     store_widget_state: bool = False, hidden_cells: int = 0,
                     kernel_prefix: Callable[[Path], list[str]] | None = None) -> Execution:
    """Execute ``nb`` (modified in place) with ``workdir`` as the kernel's cwd.

    timeout: the whole notebook's budget [s] (kernel start-up excluded), a hard limit: each
    cell gets what is left of it, and at the deadline the kernel's process group is killed
    whatever the cells do. env: the kernel's environment (default :func:`kernel_env`).
    kernel_prefix: given the folder of the kernel's sockets and connection file, the command
    put in front of the kernel's own (the grader's sandbox, :mod:`acmpc_lib.course.sandbox`).
    With ``allow_errors=False`` execution stops at the first raising cell. hidden_cells: the
    number of set-up cells the caller put in front (and removes again): cell numbers in
    ``detail`` are counted without them.
    """
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError, CellTimeoutError, DeadKernelError

    deadline: list[float] = []
    current: list[int] = [-1]

    def remaining(cell: dict) -> float:
        if not deadline:  # the first cell: the budget (and the watchdog) start now
            deadline.append(time.monotonic() + timeout)
            if process:
                watchdog.start()
        current[0] = next((i for i, c in enumerate(nb["cells"]) if c is cell),
                          current[0] + hidden_cells) - hidden_cells
        # nbclient reads 0 as "no timeout": past the deadline a cell gets 10 ms, and the
        # watchdog below has killed the kernel by then anyway
        return max(0.01, deadline[0] - time.monotonic())

    # The kernel talks over Unix sockets in a private folder, not TCP ports: with several
    # kernels starting at once (pytest workers, a class's submissions) a TCP port picked for
    # one kernel can be taken by another, and the client then waits forever for replies
    # signed with the other kernel's key.
    from jupyter_client.manager import AsyncKernelManager

    sockets = tempfile.mkdtemp(prefix="acmpc-kernel-")
    km = AsyncKernelManager(kernel_name="python3", transport="ipc",
                            ip=str(Path(sockets) / "kernel"),
                            connection_file=str(Path(sockets) / "kernel.json"))
    if kernel_prefix is not None:
        km.kernel_spec_manager = _PrefixedSpecs(prefix=kernel_prefix(Path(sockets)))
    # The Output widget that nbclient mimics (``interact`` draws into one) writes its outputs
    # into nbclient's widget state; without that state every output of an interact raises
    # KeyError(<comm id>) inside nbclient. So the state is always kept, and dropped from the
    # notebook afterwards unless the caller asked for it.
    client = NotebookClient(nb, km=km, timeout_func=remaining, allow_errors=allow_errors,
                            kernel_name="python3", shutdown_kernel="immediate",
                            startup_timeout=int(STARTUP_TIMEOUT),
                            store_widget_state=True, record_timing=False,
                            resources={"metadata": {"path": str(workdir)}})
    client.widget_registry["@jupyter-widgets/output"]["OutputModel"] = _output_widget_class()
    process: list = []
    killed: list[bool] = []

    finished: list[bool] = []

    def kill_at_deadline() -> None:
        if process and not finished and process[0].poll() is None:
            killed.append(True)
            _killpg(process[0])

    watchdog = threading.Timer(timeout, kill_at_deadline)
    watchdog.daemon = True

    def started(**_):
        provisioner = getattr(km, "provisioner", None)
        if getattr(provisioner, "process", None) is not None:
            process.append(provisioner.process)

    client.on_notebook_start = started
    client.on_notebook_complete = lambda **_: finished.append(True)
    start = time.perf_counter()
    status, detail, stopped = "ok", "every cell ran", None
    try:
        # cleanup_kc: nbclient stops only kernels it created itself, and ours is passed in
        # (km=...); without it every kernel outlived its notebook. The kernel process's own
        # output (start-up warnings, C-level prints) is not the notebook's output: that
        # arrives over the kernel protocol.
        client.execute(env=env if env is not None else kernel_env(),
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cleanup_kc=True)
    except CellTimeoutError:
        status, stopped = "timeout", current[0]
        detail = f"did not finish within {timeout:g} s (stopped in cell {stopped})"
    except DeadKernelError:
        status, stopped = "kernel died", current[0]
        detail = f"the kernel died in cell {stopped}"
    except CellExecutionError as exc:  # only with allow_errors=False
        status, stopped = "cell errors", current[0]
        text = plain(str(exc)).strip().splitlines()
        detail = f"cell {stopped} raised {text[-1] if text else 'an error'}"
    except Exception as exc:  # noqa: BLE001 - a student's notebook must never crash us
        status, stopped = "kernel died", current[0]
        detail = f"execution failed: {type(exc).__name__}: {exc}".splitlines()[0]
    finally:
        watchdog.cancel()
        _stop_kernel(km, client, process[0] if process else None)
        shutil.rmtree(sockets, ignore_errors=True)
    if killed:
        status, stopped = "timeout", current[0]
        detail = (f"did not finish within {timeout:g} s (killed at the deadline in cell "
                  f"{stopped})")
    if not store_widget_state:
        nb.get("metadata", {}).pop("widgets", None)
    seconds = time.perf_counter() - start
    errors = [i - hidden_cells for i, c in enumerate(nb["cells"]) if c["cell_type"] == "code"
              and any(o.get("output_type") == "error" for o in c.get("outputs", []))]
    if status == "ok" and errors:
        first = next(o for o in nb["cells"][errors[0] + hidden_cells]["outputs"]
                     if o.get("output_type") == "error")
        status = "cell errors"
        detail = f"{len(errors)} cell(s) raised; first: cell {errors[0]}: {error_line(first)}"
    return Execution(nb, status, detail, seconds, errors, stopped,
                     process[0].pid if process else None)


def _output_widget_class():
    """nbclient's Output-widget mimic, minus its echo of each output back to the kernel.

    The mimic sends a ``comm_msg`` on the shell channel for every output an Output widget
    receives, from the coroutine that reads IOPub, while another coroutine waits on that same
    shell socket for the cell's ``execute_reply``. Now and then that send swallows the
    socket's wake-up and the reply is never read: the run hangs at the next cell until its
    deadline (nbclient issue 312). Measured here on a notebook of 40 ``interactive_output``
    cells: 4 hangs in 12 runs with the echo (two at a time), none in 20 without it; the
    suite's test of it (``tests/course/test_execute.py``) hung 4 times in 4. The kernel's Output
    widgets then never learn their ``outputs`` (no chapter reads them); what the widgets
    showed is still kept in the notebook's widget state.
    """
    from nbclient.output_widget import OutputWidget

    class OutputWidgetWithoutEcho(OutputWidget):
        def sync_state(self) -> None:
            """Nothing goes back to the kernel (see above)."""

    return OutputWidgetWithoutEcho


def _stop_kernel(km, client, process: subprocess.Popen | None) -> None:
    """Make sure the kernel of one execution is gone, within :data:`SHUTDOWN_TIMEOUT`.

    nbclient has normally shut it down already (``cleanup_kc=True``); this covers the paths
    where it could not (start-up failed half-way, a shutdown that raised): stop the client's
    channels, then kill the kernel's process group and reap the process.
    """
    import asyncio

    from jupyter_core.utils import run_sync

    async def shutdown() -> None:
        if km.has_kernel:
            await km.shutdown_kernel(now=True)

    try:
        run_sync(lambda: asyncio.wait_for(shutdown(), SHUTDOWN_TIMEOUT))()
    except Exception:  # noqa: BLE001 - killed below
        pass
    kc = getattr(client, "kc", None)
    if kc is not None:
        try:
            kc.stop_channels()
        except Exception:  # noqa: BLE001
            pass
    if process is None:
        return
    if process.poll() is None:
        _killpg(process)
    try:
        process.wait(timeout=SHUTDOWN_TIMEOUT)
    except subprocess.TimeoutExpired:
        pass


def _killpg(process: subprocess.Popen) -> None:
    try:
        os.killpg(process.pid, signal.SIGKILL)  # the kernel leads its own session
    except OSError:
        process.kill()


def _prefixed_specs():
    from jupyter_client.kernelspec import KernelSpecManager

    class PrefixedSpecs(KernelSpecManager):
        """Kernel specs whose command starts with ``prefix`` (and names this Python)."""

        def __init__(self, prefix: list[str], **kw) -> None:
            super().__init__(**kw)
            self.prefix = prefix

        def get_kernel_spec(self, kernel_name: str):
            spec = super().get_kernel_spec(kernel_name)
            argv = list(spec.argv)
            if argv and argv[0] in {"python", "python3", f"python3.{sys.version_info[1]}"}:
                argv[0] = sys.executable
            spec.argv = [*self.prefix, *argv]
            return spec

    return PrefixedSpecs


def _PrefixedSpecs(prefix: list[str]):  # noqa: N802 - a class built on first use
    return _prefixed_specs()(prefix)
