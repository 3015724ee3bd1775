"""``acmpc figures``: files named after chapter and title, an index with captions, the static
figure of a widget."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

from acmpc_lib.course.figures import Figure, name_figures, slug
from tests.course.synthetic import figure_chapter

ROOT = Path(__file__).resolve().parents[2]


def test_slug_and_unique_names():
    assert slug("Scenario 3: joint angles [rad]") == "scenario_3_joint_angles_rad"
    assert len(slug("word " * 40)) <= 48
    figs = [Figure("07_closed_loop", 4, 0, b"", ("Scenario 3", "joint 1")),
            Figure("07_closed_loop", 5, 0, b"", ("Scenario 3",)),
            Figure("07_closed_loop", 6, 1, b"", ())]
    named = name_figures(figs)
    assert [f.name for f in named] == ["07_scenario_3.png", "07_scenario_3_2.png",
                                       "07_cell06_1.png"]
    assert named[0].caption.startswith("Scenario 3 (panels: joint 1)")
    assert "cell 6" in named[2].caption


@pytest.fixture(scope="module")
def figures(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("figs")
    (tmp / "notebooks").mkdir()
    nbformat.write(figure_chapter(), tmp / "notebooks" / "03_plots.ipynb")
    out = tmp / "out"
    proc = subprocess.run([sys.executable, "-m", "acmpc_lib", "figures", "--notebooks",
                           str(tmp / "notebooks"), "--out", str(out), "--timeout", "120", "--json"],
                          capture_output=True, text=True, timeout=100,
                          env={**__import__("os").environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr[-2000:]
    return out, json.loads(proc.stdout)


def test_names_follow_titles(figures):
    out, result = figures
    names = result["notebooks"][0]["files"]
    assert names == ["03_scenario_3_joint_angles.png", "03_contact_force_k_2.png",
                     "03_cell03_0.png", "03_contact_force_k_2_2.png",
                     "03_contact_force_k_2_3.png", "03_slope_a_3.png"]
    for n in names:
        assert (out / n).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_index_has_a_caption_per_figure(figures):
    out, result = figures
    index = (out / "index.md").read_text()
    for n in result["notebooks"][0]["files"]:
        assert f"**{n}**: " in index and f"]({n})" in index
    assert "Scenario 3: joint angles (panels: joint 1; joint 2) [03_plots, cell 1]" in index
    # the widget's figure is the one drawn for the slider's default value
    assert "slope a = 3 [03_plots, cell 5]" in index


def test_failing_chapter_is_one_line_exit_2(tmp_path):
    (tmp_path / "notebooks").mkdir()
    nb = figure_chapter()
    nb.cells[2].source = "raise ValueError('broken chapter')"
    nbformat.write(nb, tmp_path / "notebooks" / "03_plots.ipynb")
    proc = subprocess.run([sys.executable, "-m", "acmpc_lib", "figures", "--notebooks",
                           str(tmp_path / "notebooks"), "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=100,
                          env={**__import__("os").environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.splitlines() if "IPKernelApp" not in ln]
    assert len(lines) == 1 and "03_plots.ipynb failed" in lines[0] and "cell 2" in lines[0]
