"""``acmpc book``: the course as a static website that needs no network, ever.

Each chapter (its hand-out version: solution cells removed) is executed in a fresh kernel and
exported with nbconvert's ``lab`` HTML template, minus every script it would fetch
(require.js, MathJax, the widget manager, mermaid). Math is rendered at build time to MathML
(:mod:`acmpc_lib.course.mathml`), which browsers display natively; figures are written as
named PNG files (:mod:`acmpc_lib.course.figures`) and linked; an ``interact`` widget shows the
figure drawn for its default values. The site: ``index.html`` (chapter map, learning
objectives, exercises, thesis citation), one ``NN_name.html`` per chapter, ``figures.html``
(every figure with its caption) and ``figures/`` (PNGs and ``index.md``).

Why not Jupyter Book or Sphinx + MyST-NB: Jupyter Book 2 (mystmd) fetches its theme at build
time; Sphinx + MyST-NB loads MathJax from a CDN (no PyPI package ships MathJax for a local
``mathjax_path``) and exported one executed chapter about 10x slower than nbconvert here.
Executing the chapters dominates the build either way.
"""

from __future__ import annotations

import html
import re
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from acmpc_lib.course import syllabus
from acmpc_lib.course.chapters import (
    chapter_paths,
    exercise_specs,
    learning_objectives,
    strip_notebook,
)
from acmpc_lib.course.figures import Figure, collect_figures, run_chapter, write_figures
from acmpc_lib.course.mathml import MathStats, render_math, to_mathml
from acmpc_lib.errors import ACMPCError

SITE_CSS = """
body.acmpc-site { font-family: system-ui, sans-serif; max-width: 70rem; margin: 0 auto;
  padding: 1rem 2rem; line-height: 1.5; }
nav.acmpc-nav { position: sticky; top: 0; background: #f5f5f5; padding: .5rem 1rem;
  border-bottom: 1px solid #ccc; z-index: 10; font-family: system-ui, sans-serif; }
nav.acmpc-nav a { margin-right: 1.2rem; }
table.acmpc-map { border-collapse: collapse; width: 100%; }
table.acmpc-map td, table.acmpc-map th { border: 1px solid #ccc; padding: .4rem .6rem;
  vertical-align: top; text-align: left; }
figure.acmpc-fig { display: inline-block; width: 30rem; max-width: 100%; margin: .5rem;
  vertical-align: top; }
figure.acmpc-fig img { max-width: 100%; border: 1px solid #ddd; }
code.math-error { color: #a00; }
math[display="block"] { margin: .6em 0; }
"""

_TEMPLATE = """{%- extends 'lab/index.html.j2' -%}
{%- block html_head_js -%}{%- endblock html_head_js -%}
{% block jupyter_widgets %}{% endblock jupyter_widgets %}
{%- block html_head_js_mathjax -%}{%- endblock html_head_js_mathjax -%}
{%- block html_head_js_mermaidjs -%}{%- endblock html_head_js_mermaidjs -%}
{% block extra_css %}<style type="text/css">{{ resources.acmpc_css }}</style>{% endblock %}
{%- block body_header -%}
{{ super() }}
{{ resources.acmpc_nav }}
{%- endblock body_header -%}
"""

_EXTERNAL = re.compile(r"""<(script|link|img|iframe)\b[^>]*\b(?:src|href)\s*=\s*["']?"""
                       r"""(?:https?:)?//[^>]*>(?:\s*</script>)?""", re.IGNORECASE)


@dataclass
class ChapterPage:
    """One built chapter: stem, title, page file, figures, exercises ``[(id, title)]``,
    build seconds."""

    stem: str
    title: str
    page: str
    figures: list[Figure]
    exercises: list[tuple[str, str]]
    thesis: str
    seconds: float
    objectives: list[str] = field(default_factory=list)


@dataclass
class Site:
    """What :func:`build_site` wrote."""

    out: Path
    chapters: list[ChapterPage]
    math: MathStats = field(default_factory=MathStats)
    seconds: float = 0.0


def _nav(chapters: list[tuple[str, str]], current: str | None) -> str:
    links = ['<a href="index.html">Course</a>', '<a href="figures.html">Figures</a>']
    for stem, _ in chapters:
        label = stem[:2]
        links.append(f"<b>{label}</b>" if stem == current else f'<a href="{stem}.html">{label}</a>')
    return '<nav class="acmpc-nav">' + " ".join(links) + "</nav>"


def _title(nb: dict, stem: str) -> tuple[str, str]:
    """Chapter title (first heading) and its thesis line (``*Thesis ...*``)."""
    first = next((c["source"] for c in nb["cells"] if c["cell_type"] == "markdown"), "")
    m = re.search(r"^#\s+(.+)$", first, re.MULTILINE)
    t = re.search(r"^\*(Thesis[^*]+)\*\s*$", first, re.MULTILINE)
    thesis = t.group(1).strip() if t else ""
    title = m.group(1).strip() if m else stem
    if not thesis:
        p = re.search(r"\((thesis[^)]*)\)", title)
        thesis = p.group(1) if p else ""
    return title, thesis


def _render_math_everywhere(nb: dict, stats: MathStats) -> None:
    for cell in nb["cells"]:
        if cell["cell_type"] == "markdown":
            cell["source"] = render_math(cell["source"], stats)
            continue
        for out in cell.get("outputs", []) if cell["cell_type"] == "code" else []:
            data = out.get("data", {})
            if "text/markdown" in data:
                data["text/markdown"] = render_math(data["text/markdown"], stats)
            if "text/latex" in data and not {"text/html", "image/png"} & set(data):
                latex = data.pop("text/latex").strip().strip("$")
                try:
                    data["text/html"] = to_mathml(latex, display=True)
                    stats.rendered += 1
                except Exception:  # noqa: BLE001
                    stats.failed.append(latex)
                    data["text/plain"] = latex


def _link_figures(nb: dict, figs: list[Figure]) -> None:
    it = iter(figs)
    for cell in nb["cells"]:
        for out in cell.get("outputs", []) if cell["cell_type"] == "code" else []:
            if "image/png" in out.get("data", {}):
                f = next(it)
                out["data"]["image/png"] = ""
                out.setdefault("metadata", {})["filenames"] = {"image/png": f"figures/{f.name}"}
                out["metadata"].setdefault("image/png", {})["alt"] = f.caption


def _exporter():
    import jinja2
    from nbconvert import HTMLExporter

    return HTMLExporter(template_name="lab", template_file="acmpc_chapter.html.j2",
                        extra_loaders=[jinja2.DictLoader({"acmpc_chapter.html.j2": _TEMPLATE})],
                        embed_images=False, exclude_input_prompt=True,
                        exclude_output_prompt=True)


def strip_external(page: str) -> str:
    """Remove every tag that would load a script, style or image from another host."""
    return _EXTERNAL.sub("", page)


def _page(title: str, body: str, nav: str) -> str:
    return (f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><meta name='viewport'"
            f" content='width=device-width, initial-scale=1'><title>{html.escape(title)}</title>"
            f"<style>{SITE_CSS}</style></head><body class='acmpc-site'>{nav}<main>{body}</main>"
            "</body></html>")


def build_site(root: Path, out: Path, *, only: list[str] | None = None,
               timeout: float = 600) -> Site:
    """Build the course website of the course folder ``root`` into ``out``.

    Raises :class:`~acmpc_lib.errors.ACMPCError` naming the chapter and cell if a chapter
    fails to execute.
    """
    import nbformat

    start = time.perf_counter()
    paths = chapter_paths(root, only)
    out.mkdir(parents=True, exist_ok=True)
    (out / "figures").mkdir(exist_ok=True)
    stats = MathStats()
    titles = []
    for p in paths:
        titles.append((p.stem, _title(nbformat.read(p, as_version=4), p.stem)[0]))
    exporter = _exporter()
    pages: list[ChapterPage] = []
    all_figs: list[Figure] = []
    for path in paths:
        nb = strip_notebook(nbformat.read(path, as_version=4))
        title, thesis = _title(nb, path.stem)
        specs = exercise_specs(nb)
        run = run_chapter(path, timeout=timeout, nb=nb)
        if run.status != "ok":
            raise ACMPCError(f"{path.name} failed while building the site: {run.detail}",
                             hint="run the chapter in JupyterLab and fix it first.")
        figs = collect_figures(path.stem, run.nb)
        _link_figures(run.nb, figs)
        _render_math_everywhere(run.nb, stats)
        run.nb["metadata"].pop("widgets", None)
        run.nb["metadata"]["title"] = title
        body, _ = exporter.from_notebook_node(
            run.nb, resources={"acmpc_css": SITE_CSS, "acmpc_nav": _nav(titles, path.stem),
                               "metadata": {"name": title}})
        (out / f"{path.stem}.html").write_text(strip_external(body), encoding="utf-8")
        for f in figs:
            (out / "figures" / f.name).write_bytes(f.png)
        all_figs += figs
        pages.append(ChapterPage(path.stem, title, f"{path.stem}.html", figs,
                                 [(e.id, e.title) for e in specs], thesis, run.seconds,
                                 learning_objectives(nb)))
    if stats.failed:
        warnings.warn(f"{len(stats.failed)} formula(s) could not be converted to MathML and are "
                      f"shown as LaTeX, e.g. {stats.failed[0][:80]!r}", UserWarning, stacklevel=2)
    write_figures(all_figs, out / "figures", index_title="Figures of the course")
    (out / "figures.html").write_text(_figure_index(pages, titles), encoding="utf-8")
    (out / "index.html").write_text(_landing(pages, titles), encoding="utf-8")
    return Site(out, pages, stats, time.perf_counter() - start)


def _md(text: str) -> str:
    """Inline markdown with math, for titles on the landing page."""
    from nbconvert.filters.markdown_mistune import markdown2html_mistune

    html_text = markdown2html_mistune(render_math(text)).strip()
    return re.sub(r"^<p>(.*)</p>$", r"\1", html_text, flags=re.DOTALL)


def _landing(pages: list[ChapterPage], titles: list[tuple[str, str]]) -> str:
    rows = []
    for p in pages:
        obj = p.objectives
        objectives = "<ul>" + "".join(f"<li>{_md(o)}</li>" for o in obj) + "</ul>" if obj else ""
        exercises = "<ul>" + "".join(f"<li>Exercise {html.escape(i)}: {_md(t)}</li>"
                                     for i, t in p.exercises) + "</ul>"
        sections = syllabus.THESIS_SECTIONS.get(p.stem[:2], p.thesis)
        rows.append(f"<tr><td><a href='{p.page}'>{_md(p.title)}</a></td>"
                    f"<td>{html.escape(sections)}</td><td>{objectives}</td><td>{exercises}</td>"
                    f"<td>{len(p.figures)}</td></tr>")
    body = (f"<h1>{html.escape(syllabus.TITLE)}</h1>"
            "<p>A chaptered course on approximate constrained model predictive control (ACMPC) "
            "of a two-link arm that must slide on a table. Each chapter page is the executed "
            "notebook; exercises show the check's hint for the hand-out's starting values "
            "(solutions are not part of the site). Run the chapters yourself with "
            "<code>jupyter lab notebooks/</code>.</p>"
            f"<p><b>Based on:</b> <cite>{html.escape(syllabus.CITATION)}</cite></p>"
            "<h2>Chapter map</h2><table class='acmpc-map'><tr><th>Chapter</th><th>Thesis</th>"
            "<th>Learning objectives</th><th>Exercises</th><th>Figures</th></tr>"
            + "".join(rows) + "</table>"
            "<p><a href='figures.html'>All figures with captions</a> (files and "
            "<a href='figures/index.md'>index.md</a> in <code>figures/</code>).</p>")
    return _page(syllabus.TITLE, body, _nav(titles, None))


def _figure_index(pages: list[ChapterPage], titles: list[tuple[str, str]]) -> str:
    parts = ["<h1>Figures</h1>"]
    for p in pages:
        parts.append(f"<h2><a href='{p.page}'>{_md(p.title)}</a></h2>")
        for f in p.figures:
            alt = html.escape(f.caption, quote=True)  # the plain text, TeX and all
            parts.append(f"<figure class='acmpc-fig' id='{f.name[:-4]}'><a href='figures/{f.name}'>"
                         f"<img src='figures/{f.name}' alt='{alt}' loading='lazy'></a>"
                         f"<figcaption><code>{f.name}</code>: {_md(f.caption)}</figcaption>"
                         "</figure>")
    return _page("Figures", "".join(parts), _nav(titles, None))
