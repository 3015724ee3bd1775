"""The course website in a real browser: served on loopback, math rendered, figures load, and
not one request leaves 127.0.0.1."""

from __future__ import annotations

import functools
import os
import subprocess
import sys
import threading
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer

import pytest

from tests.browser.conftest import ROOT, SHOTS, Watch


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The site of chapter 1, built by the CLI and served on a loopback port."""
    out = tmp_path_factory.mktemp("site") / "site"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-m", "acmpc_lib", "book", "--out", str(out),
                           "--only", "01", "--json"], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=100)
    assert proc.returncode == 0, proc.stderr[-2000:]
    handler = functools.partial(_QuietHandler, directory=str(out))
    server = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}", out
    server.shutdown()
    server.server_close()


class _QuietHandler(SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


def _images_loaded(page) -> tuple[int, list[str]]:
    imgs = page.evaluate("""() => Array.from(document.images).map(
        i => [i.getAttribute('src'), i.complete && i.naturalWidth > 0])""")
    return len(imgs), [src for src, ok in imgs if not ok]


def test_chapter_page_offline(browser, site):
    base, out = site
    context = browser.new_context(viewport={"width": 1200, "height": 1600})
    watch = Watch(context)
    page = watch.attach(context.new_page())
    page.goto(f"{base}/01_komo_structure.html", wait_until="load")
    page.evaluate("() => Promise.all(Array.from(document.images).map(i => i.decode ? "
                  "i.decode().catch(() => null) : null))")
    n_math = page.locator("math").count()
    assert n_math > 10
    # MathML is laid out by the browser: a rendered formula has a size
    box = page.locator("math").first.bounding_box()
    assert box and box["width"] > 0 and box["height"] > 0
    prose = page.evaluate("""() => Array.from(document.querySelectorAll(
        '.jp-RenderedMarkdown, .jp-MarkdownOutput')).map(e => e.innerText).join('\\n')""")
    assert len(prose) > 1000 and "$" not in prose
    n_img, broken = _images_loaded(page)
    assert n_img >= 3 and not broken
    assert page.locator("text=Not yet solved").count() >= 1  # exercises with their hints
    page.screenshot(path=str(SHOTS / "site_chapter01.png"), full_page=False)
    page.locator("math[display=block]").first.scroll_into_view_if_needed()
    page.screenshot(path=str(SHOTS / "site_chapter01_math.png"))
    assert not watch.external, watch.external
    assert not watch.errors, watch.errors
    assert all(u.startswith(base) for u in watch.requests)
    context.close()


def test_landing_and_figure_index(browser, site):
    base, out = site
    context = browser.new_context(viewport={"width": 1200, "height": 1000})
    watch = Watch(context)
    page = watch.attach(context.new_page())
    page.goto(f"{base}/index.html", wait_until="load")
    text = page.inner_text("body")
    assert "Approximate constrained model predictive control of compliant motion involving " \
           "contact" in text and "Master thesis" in text
    assert "Learning objectives" in text and "Exercise 1.1" in text
    page.screenshot(path=str(SHOTS / "site_index.png"))
    page.click("text=All figures with captions")
    page.wait_for_load_state("load")
    page.evaluate("() => Promise.all(Array.from(document.images).map(i => "
                  "i.decode().catch(() => null)))")
    n_img, broken = _images_loaded(page)
    captions = page.locator("figcaption").all_inner_texts()
    assert n_img == len(captions) >= 3 and not broken
    assert all("01_komo_structure" in c for c in captions)
    page.screenshot(path=str(SHOTS / "site_figures.png"))
    assert not watch.external and not watch.errors, (watch.external, watch.errors)
    context.close()
