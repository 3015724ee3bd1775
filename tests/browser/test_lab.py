"""JupyterLab in a real browser: chapter 7 runs, an ipywidgets slider redraws its figure, and
the browser console stays free of errors.

The server is started by the test on a loopback port with a random token, on a copy of the
chapters (so nothing is saved into the repository). The test relies only on "the chapter has
an ipywidgets slider whose output shows an image", not on particular cells.
"""

from __future__ import annotations

import os
import secrets
import shutil
import socket
import subprocess
import sys
import time
import urllib.request

import pytest

from tests.browser.conftest import ROOT, SHOTS, Watch

CHAPTER = "07_closed_loop.ipynb"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("lab")
    (tmp / "notebooks").mkdir()
    shutil.copy2(ROOT / "notebooks" / CHAPTER, tmp / "notebooks" / CHAPTER)
    shutil.copytree(ROOT / "data", tmp / "data")
    for d in ("config", "runtime", "workspaces", "settings"):
        (tmp / d).mkdir()
    # every cell rendered (no virtual scrolling), no news pop-up
    for ext, settings in (("notebook-extension/tracker", '{"windowingMode": "none"}'),
                          ("apputils-extension/notification", '{"fetchNews": "false"}')):
        f = tmp / "settings" / "@jupyterlab" / f"{ext}.jupyterlab-settings"
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(settings)
    port, token = _free_port(), secrets.token_hex(16)
    env = dict(os.environ, PYTHONPATH=str(ROOT),
               MPLBACKEND="module://matplotlib_inline.backend_inline",
               JUPYTER_CONFIG_DIR=str(tmp / "config"), JUPYTER_RUNTIME_DIR=str(tmp / "runtime"))
    cmd = [sys.executable, "-m", "jupyterlab", "--no-browser", "--allow-root",
           "--ServerApp.ip=127.0.0.1", f"--ServerApp.port={port}",
           f"--IdentityProvider.token={token}", f"--ServerApp.root_dir={tmp}",
           "--ServerApp.port_retries=0", f"--LabApp.workspaces_dir={tmp / 'workspaces'}",
           f"--LabApp.user_settings_dir={tmp / 'settings'}",
           "--LabApp.news_url=", "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate"]
    log = (tmp / "lab.log").open("w")
    proc = subprocess.Popen(cmd, cwd=tmp, env=env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 120
    while True:
        try:
            urllib.request.urlopen(f"{base}/api/status?token={token}", timeout=2).read()
            break
        except OSError:
            if proc.poll() is not None or time.monotonic() > deadline:
                proc.kill()
                pytest.fail("JupyterLab did not start: "
                            + (tmp / "lab.log").read_text()[-2000:], pytrace=False)
            time.sleep(0.5)
    yield base, token
    proc.terminate()
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
    log.close()


_OUTPUT_IMAGES = """() => Array.from(document.querySelectorAll('.widget-output img'))
    .map(i => i.src.slice(-200))"""


def _wait_for_idle_kernel(page, seconds: float) -> None:
    """Accept the "Select Kernel" dialog if Lab asks, until the status bar says Idle."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        accept = page.locator(".jp-Dialog .jp-mod-accept")
        if accept.count() and accept.first.is_visible():
            accept.first.click()
        status = page.locator(".jp-StatusBar-TextItem", has_text="Python 3")
        if status.count() and status.first.inner_text().strip().endswith("Idle"):
            return
        time.sleep(0.5)
    pytest.fail("the chapter's kernel did not become idle", pytrace=False)


# longer than the suite's 120 s: this test starts JupyterLab (deadline 120 s), runs all of
# chapter 7 in the browser's kernel (deadline 300 s: 15 s on an idle machine, over 150 s on a
# loaded one) and redraws after a slider move (120 s); this bounds their sum
@pytest.mark.timeout(600)
def test_chapter7_runs_and_a_slider_redraws(browser, lab):
    base, token = lab
    context = browser.new_context(viewport={"width": 1400, "height": 1000})
    watch = Watch(context)
    page = watch.attach(context.new_page())
    page.set_default_timeout(60_000)
    try:
        _drive(page, base, token)
    except Exception:
        page.screenshot(path=str(SHOTS / "lab_ch07_failure.png"))
        raise
    assert not watch.errors, watch.errors
    context.close()


def _drive(page, base: str, token: str) -> None:
    page.goto(f"{base}/lab/tree/notebooks/{CHAPTER}?token={token}", wait_until="load")
    page.locator(".jp-Notebook .jp-Cell").first.wait_for()
    _wait_for_idle_kernel(page, 120)
    page.locator(".jp-Notebook .jp-Cell").first.click()
    page.locator(".lm-MenuBar-itemLabel", has_text="Run").first.click()
    page.locator(".lm-Menu-itemLabel", has_text="Run All Cells").first.click()
    slider = page.locator(".widget-slider .noUi-handle, .widget-slider input[type=range]").first
    slider.wait_for(state="attached", timeout=300_000)
    page.wait_for_function(f"({_OUTPUT_IMAGES})().length > 0", timeout=300_000)
    page.locator(".jp-Notebook-ExecutionIndicator[data-status='idle']").first.wait_for(
        timeout=300_000)
    before = page.evaluate(_OUTPUT_IMAGES)
    slider.scroll_into_view_if_needed()
    page.screenshot(path=str(SHOTS / "lab_ch07_before_slider.png"))
    slider.focus()
    page.keyboard.press("ArrowRight")
    page.wait_for_function(
        f"(before) => {{ const now = ({_OUTPUT_IMAGES})(); return now.length > 0 && "
        "now.join() !== before.join(); }", arg=before, timeout=120_000)
    page.locator(".jp-Notebook-ExecutionIndicator[data-status='idle']").first.wait_for()
    page.screenshot(path=str(SHOTS / "lab_ch07_after_slider.png"))
    tracebacks = page.evaluate("""() => Array.from(document.querySelectorAll(
        '.jp-OutputArea-output')).filter(e => /Traceback|Error:/.test(e.innerText)
        && e.getAttribute('data-mime-type') === 'application/vnd.jupyter.stderr').length""")
    assert tracebacks == 0, "a cell raised in JupyterLab"
