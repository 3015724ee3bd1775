"""Figures of executed chapters, named after their chapter and what they show.

A chapter runs with a small set-up cell (removed again afterwards) that makes the inline
matplotlib backend attach the figure's suptitle and axes titles to every PNG it displays
(output metadata ``acmpc_figure``). That survives notebooks being edited in parallel: a
figure is named ``NN_<slug of its first title>.png`` (suptitle first, else the first axes
title), falling back to ``NN_cell<cell>_<k>.png`` for a figure without any title. Figures a
widget shows (``interact``) are taken from the Output widgets' stored state, i.e. the figure
drawn for the widgets' default values.
"""

from __future__ import annotations

import base64
import re
from dataclasses import dataclass
from pathlib import Path

from acmpc_lib.course.execute import Execution, execute_notebook, kernel_env

#: output metadata key with ``{"suptitle": str, "titles": [str, ...]}``
FIGURE_META = "acmpc_figure"
#: marks the outputs the book inlined from a widget's stored state
WIDGET_STATIC = "acmpc_widget_static"

_SETUP = '''
def _acmpc_titles():
    import matplotlib_inline.backend_inline as _bi
    _orig = _bi._fetch_figure_metadata
    def _fetch(fig, _orig=_orig):
        md = dict(_orig(fig) or {})
        sup = getattr(fig, "_suptitle", None)
        titles = [t for ax in fig.axes
                  for t in (ax.get_title(), ax.get_title("left"), ax.get_title("right")) if t]
        md["acmpc_figure"] = {"suptitle": sup.get_text() if sup is not None else "",
                              "titles": titles}
        return md
    _bi._fetch_figure_metadata = _fetch
try:
    _acmpc_titles()
except Exception:
    pass
del _acmpc_titles
'''


@dataclass(frozen=True)
class Figure:
    """One PNG of a chapter: chapter stem, cell index, k-th PNG of the cell, its bytes, the
    titles found (suptitle first), and the file name and caption it gets."""

    chapter: str
    cell: int
    k: int
    png: bytes
    titles: tuple[str, ...]
    name: str = ""
    caption: str = ""


def run_chapter(path: Path, *, timeout: float, nb: dict | None = None,
                allow_errors: bool = False) -> Execution:
    """Execute a chapter notebook (``nb``, default: the file at ``path``) in a fresh kernel
    in the chapter's folder (inline backend, titles recorded, widget state stored, widget
    outputs inlined as static outputs). The set-up cell is removed again, so cell indices
    are those of the notebook."""
    import nbformat

    if nb is None:
        nb = nbformat.read(path, as_version=4)
    nb.cells.insert(0, nbformat.v4.new_code_cell(_SETUP))
    env = kernel_env({"MPLBACKEND": "module://matplotlib_inline.backend_inline"})
    run = execute_notebook(nb, path.parent, timeout=timeout, env=env,
                           allow_errors=allow_errors, store_widget_state=True, hidden_cells=1)
    del nb.cells[0]
    inline_widget_outputs(nb)
    return run


def _widget_outputs(state: dict, model_id: str, seen: set[str]) -> list[dict]:
    if model_id in seen or model_id not in state:
        return []
    seen.add(model_id)
    model = state[model_id]
    st = model.get("state", {})
    outs = list(st.get("outputs", [])) if model.get("model_name") == "OutputModel" else []
    refs = re.findall(r"IPY_MODEL_([0-9a-f]+)", str(st.get("children", "")))
    for ref in refs:
        outs += _widget_outputs(state, ref, seen)
    return outs


def inline_widget_outputs(nb: dict) -> None:
    """Replace each widget view in a cell's outputs by the outputs its Output widgets hold
    (in place): the static default figure of an ``interact``."""
    state = nb.get("metadata", {}).get("widgets", {}).get(
        "application/vnd.jupyter.widget-state+json", {}).get("state", {})
    for cell in nb["cells"]:
        if cell["cell_type"] != "code":
            continue
        new = []
        for out in cell.get("outputs", []):
            view = out.get("data", {}).get("application/vnd.jupyter.widget-view+json")
            if not view:
                new.append(out)
                continue
            for o in _widget_outputs(state, view.get("model_id", ""), set()):
                o = dict(o)
                o["metadata"] = dict(o.get("metadata", {})) | {WIDGET_STATIC: True}
                new.append(o)
        cell["outputs"] = new


def collect_figures(chapter: str, nb: dict) -> list[Figure]:
    """Every PNG in the outputs of an executed notebook, named and captioned."""
    figs = []
    for ci, cell in enumerate(nb["cells"]):
        k = 0
        for out in cell.get("outputs", []) if cell["cell_type"] == "code" else []:
            png = out.get("data", {}).get("image/png")
            if not png:
                continue
            meta = out.get("metadata", {}).get(FIGURE_META, {})
            titles = tuple(t for t in [meta.get("suptitle", "")] + list(meta.get("titles", []))
                           if t and t.strip())
            figs.append(Figure(chapter, ci, k, base64.b64decode(png), titles))
            k += 1
    return name_figures(figs)


def slug(text: str, limit: int = 48) -> str:
    """``"Scenario 3: joint angles [rad]"`` -> ``"scenario_3_joint_angles_rad"``."""
    s = re.sub(r"[^a-z0-9]+", "_", text.lower().replace("$", "")).strip("_")
    if len(s) > limit:
        s = s[:limit].rsplit("_", 1)[0]
    return s


def name_figures(figs: list[Figure]) -> list[Figure]:
    """Give each figure a unique file name and a caption."""
    used: dict[str, int] = {}
    named = []
    for f in figs:
        number = f.chapter[:2]
        base = slug(f.titles[0]) if f.titles else ""
        base = f"{number}_{base}" if base else f"{number}_cell{f.cell:02d}_{f.k}"
        used[base] = used.get(base, 0) + 1
        name = base if used[base] == 1 else f"{base}_{used[base]}"
        titles = list(dict.fromkeys(" ".join(t.split()) for t in f.titles))
        title = titles[0] if titles else f"Figure {f.k + 1} of cell {f.cell}"
        if len(titles) > 1:
            panels = "; ".join(titles[1:4]) + ("; ..." if len(titles) > 4 else "")
            title += f" (panels: {panels})"
        caption = f"{title} [{f.chapter}, cell {f.cell}]"
        named.append(Figure(f.chapter, f.cell, f.k, f.png, f.titles, name + ".png", caption))
    return named


def write_figures(figs: list[Figure], out: Path, *, index_title: str = "Figures") -> Path:
    """Write the PNGs into ``out`` and ``out/index.md`` with one caption per figure."""
    out.mkdir(parents=True, exist_ok=True)
    lines = [f"# {index_title}", "", f"{len(figs)} figures, named after chapter and title.", ""]
    chapter = None
    for f in figs:
        (out / f.name).write_bytes(f.png)
        if f.chapter != chapter:
            chapter = f.chapter
            lines += [f"## {chapter}", ""]
        lines += [f"![{f.caption}]({f.name})", "", f"**{f.name}**: {f.caption}", ""]
    index = out / "index.md"
    index.write_text("\n".join(lines), encoding="utf-8")
    return index
