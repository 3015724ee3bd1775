"""``execute_notebook``: every kernel it starts is gone when it returns, whatever the outcome
(a kernel left running held the stdout pipe of ``acmpc book`` open, so a caller waiting for
that pipe to close hung; a timed-out endless loop kept burning a core)."""

from __future__ import annotations

import os

import nbformat
import pytest

from acmpc_lib.course.execute import execute_notebook


def _nb(*sources: str) -> nbformat.NotebookNode:
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(s) for s in sources])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    return nb


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.parametrize("kind,sources,status", [
    ("ok", ("x = 1",), "ok"),
    ("raises", ("raise ValueError('bad')",), "cell errors"),
    ("endless", ("while True:\n    pass",), "timeout"),
    ("exits", ("import os\nos._exit(3)",), "kernel died"),
])
def test_the_kernel_is_gone_afterwards(kind, sources, status, tmp_path):
    run = execute_notebook(_nb(*sources), tmp_path, timeout=3)
    assert run.status == status, (kind, run.detail)
    assert run.kernel_pid is not None, kind
    # reaped, not a zombie: the pid no longer exists
    assert not _alive(run.kernel_pid), f"{kind}: kernel {run.kernel_pid} still running"


def test_an_interact_widget_runs_without_the_widget_state_kept(tmp_path):
    """nbclient's Output-widget mimic (``interact`` draws into one) needs its widget state;
    without it every output raised KeyError(<comm id>) and the run ended as 'kernel died'."""
    nb = _nb("import ipywidgets as widgets\n\ndef f(a=3):\n    print('a is', a)\n\n"
             "widgets.interact(f, a=widgets.IntSlider(3, 1, 9));",
             "out = widgets.Output()\ndisplay(out)\nwith out:\n    print('inside')\n"
             "out.clear_output()\nprint('after')")
    run = execute_notebook(nb, tmp_path, timeout=60)
    assert run.status == "ok", run.detail
    assert "widgets" not in nb.metadata  # not asked for: not stored in the notebook
    assert "after" in "".join(o.get("text", "") for o in nb.cells[1].outputs)
