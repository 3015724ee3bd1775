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
    run = execute_notebook(_nb(*sources), tmp_path, timeout=1.5)  # the endless loop burns it
    assert run.status == status, (kind, run.detail)
    assert run.kernel_pid is not None, kind
    # reaped, not a zombie: the pid no longer exists
    assert not _alive(run.kernel_pid), f"{kind}: kernel {run.kernel_pid} still running"


def test_the_budget_starts_at_the_first_cell_not_at_the_kernels_start(tmp_path):
    """Kernel start-up is outside the budget (the docstring's rule): even a budget far shorter
    than a start-up stops the run in cell 0, with a ready kernel killed at its deadline, not
    a kernel killed half-started (which nbclient took seconds to notice, in no cell)."""
    run = execute_notebook(_nb("import time\ntime.sleep(5)", "y = 2"), tmp_path, timeout=1e-9)
    assert run.status == "timeout" and run.stopped_at == 0, run.detail
    assert "in cell 0" in run.detail
    assert run.kernel_pid is not None and not _alive(run.kernel_pid)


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


def test_the_output_widget_mimic_sends_nothing_to_the_kernel():
    """The one send that could hang a run (nbclient issue 312): the mimic's echo of its outputs
    on the shell channel. Ours records the output and sends nothing."""
    from acmpc_lib.course.execute import _output_widget_class

    class NoSend:
        session = shell_channel = None  # any use raises AttributeError

    class Executor:
        widget_state = {"c1": {}}

    w = _output_widget_class()("c1", {"outputs": []}, NoSend(), Executor())
    msg = {"msg_type": "stream", "parent_header": {},
           "content": {"name": "stdout", "text": "hello"}, "header": {"msg_type": "stream"}}
    w.output([], msg, None, 0)
    w.clear_output([], {"parent_header": {}, "content": {"wait": False}}, 0)
    assert Executor.widget_state["c1"]["outputs"] == []
    w.output([], msg, None, 0)
    assert Executor.widget_state["c1"]["outputs"][0]["text"] == "hello"


# a widget cell followed by a plain one, many times: with nbclient's echo this hung about one
# run in two at some cell (the run then took its whole 60 s); without it, 4-8 s
@pytest.mark.timeout(100)
def test_many_widget_cells_in_a_row_do_not_hang(tmp_path):
    widget = ("def f(a=1.0, b=2):\n    print('a', a, 'b', b)\n"
              "c = {'a': widgets.FloatSlider(1.0), 'b': widgets.IntSlider(2)}\n"
              "display(widgets.HBox(list(c.values())), widgets.interactive_output(f, c))")
    sources = ["import ipywidgets as widgets\nfrom IPython.display import display"]
    for i in range(40):
        sources += [widget, f"print('after widget {i}')"]
    nb = _nb(*sources)
    run = execute_notebook(nb, tmp_path, timeout=60, store_widget_state=True)
    assert run.status == "ok", run.detail
    assert "after widget 39" in "".join(o.get("text", "") for o in nb.cells[-1].outputs)
    state = nb.metadata["widgets"]["application/vnd.jupyter.widget-state+json"]["state"]
    shown = [o.get("text", "") for m in state.values() if m["model_name"] == "OutputModel"
             for o in m["state"].get("outputs", [])]
    assert shown.count("a 1.0 b 2\n") == 40  # each widget's output kept in its state
