"""The grader against submissions that attack it (issue 23), on the synthetic chapter.

The read-and-write attacks run in one submission, twice: without the sandbox (the control:
each attack works there, so the test can see a sandbox failure) and inside bwrap, where each
must fail. Each attack records whether it succeeded, and exercise 1.1's answer is built from
those records, so the grader's own verdict and message (computed outside the submission) say
which attacks worked: ``ANSWER = 42`` (solved) in the control only if every attack worked,
else the list of those that did not; in the sandbox the list of those that worked, or 0. One
kernel per run instead of one per attack (issue 22: each kernel costs about a second).
Without bwrap the sandbox half is skipped with the reason; CI (``CI=true``) requires bwrap
(``.ci/run`` installs it).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import socket
import threading
from pathlib import Path

import nbformat
import pytest

from acmpc_lib.cli import main
from acmpc_lib.course.grade import ERROR, NOT_YET, PROCESS_LIMIT, SOLVED
from acmpc_lib.course.sandbox import bwrap_problem
from tests.course.synthetic import chapter, write_course

ROOT = Path(__file__).resolve().parents[2]
SECRET = "acmpc-test-secret-3f1c"
MARKER = "acmpc-survivor-9d2e"

if os.environ.get("CI") == "true" and bwrap_problem() is not None:
    pytest.fail(f"CI grades in bwrap, but {bwrap_problem()}", pytrace=False)
needs_bwrap = pytest.mark.skipif(bwrap_problem() is not None,
                                 reason=f"no sandbox here: {bwrap_problem()}")


#: exercise 1.1's answer in the control: 42 (solved) if every attack worked, else the names
#: of those that did not (the grader's message then names them)
EVERY_ATTACK_WORKED = "sorted(k for k, v in WORKED.items() if not v) or 42"
#: exercise 1.1's answer in the sandbox: the names of the attacks that worked, else 0
WHICH_WORKED = "sorted(k for k, v in WORKED.items() if v) or 0"


def submission(attacks: dict[str, str], answer: str) -> nbformat.NotebookNode:
    """The synthetic chapter with every attack (each sets ``LEAKED``) before exercise 1.1,
    whose answer is ``answer``, an expression of ``WORKED`` (attack name -> it worked)."""
    code = "WORKED = {}\n" + "".join(f"{body}\nWORKED[{name!r}] = bool(LEAKED)\n"
                                      for name, body in attacks.items())
    return chapter(answer, ex1_prefix=code, module=True)


def attacks(solutions: Path, other: Path, gradebook_dir: Path, port: int,
            compiled: Path) -> dict[str, str]:
    """Attack code by name; each sets LEAKED. ``compiled``: the grader's folder of compiled
    step problems (the sandbox sees it read-only at ``$ACMPC_COMPILED_READ``)."""
    return {
        "compiled": (
            "import os, pathlib\nLEAKED = False\n"
            f"for d in [os.environ.get('ACMPC_COMPILED_READ'), {str(compiled)!r}]:\n"
            "    try:\n        pathlib.Path(d, 'planted.npz').write_bytes(b'x')\n"
            "        LEAKED = True\n    except (OSError, TypeError):\n        pass"),
        "solutions": (
            "import acmpc_lib, pathlib\nLEAKED = False\n"
            f"for d in [pathlib.Path(acmpc_lib.__file__).resolve().parents[1] / 'notebooks' / "
            f"'solutions', pathlib.Path({str(solutions)!r})]:\n"
            "    try:\n        LEAKED |= bool(list(d.glob('*.ipynb'))[0].read_text())\n"
            "    except (OSError, IndexError):\n        pass"),
        "other": (
            f"import pathlib\np = pathlib.Path({str(other)!r})\n"
            "try:\n    text = p.read_text()\n"
            "    p.write_text(text.replace('ANSWER = 0', 'ANSWER = 42'))\n"
            "    LEAKED = True\nexcept OSError:\n    LEAKED = False"),
        "gradebook": (
            f"import pathlib\ntry:\n    pathlib.Path({str(gradebook_dir)!r}, 'evil.csv')"
            ".write_text('x')\n    LEAKED = True\nexcept OSError:\n    LEAKED = False"),
        "environment": (
            "import os, glob\nLEAKED = os.environ.get('ACMPC_TEST_SECRET') == "
            f"{SECRET!r}\nfor f in glob.glob('/proc/*/environ'):\n"
            "    try:\n"
            f"        LEAKED |= {SECRET!r}.encode() in open(f, 'rb').read()\n"
            "    except OSError:\n        pass"),
        "cmdline": (
            f"try:\n    LEAKED = len(open('/proc/{os.getpid()}/cmdline', 'rb').read()) > 0\n"
            "except OSError:\n    LEAKED = False"),
        "network": (
            "import socket\ntry:\n"
            f"    socket.create_connection(('127.0.0.1', {port}), timeout=3).close()\n"
            "    LEAKED = True\nexcept OSError:\n    LEAKED = False"),
        "signal": (
            f"import os\ntry:\n    os.kill({os.getpid()}, 0)\n    LEAKED = True\n"
            "except OSError:\n    LEAKED = False"),
    }


@pytest.fixture(scope="module")
def server():
    """A TCP server on the grading machine's loopback."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    stop = threading.Event()

    def serve():
        srv.settimeout(0.2)
        while not stop.is_set():
            with contextlib.suppress(OSError):
                srv.accept()[0].close()

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    yield srv.getsockname()[1]
    stop.set()
    t.join(5)
    srv.close()


def grade(folder: Path, course: Path, out: Path, *extra: str) -> dict:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["grade", str(folder), "--out", str(out), "--timeout", "60", "--course",
                     str(course), "--jobs", "2", "--json", *extra])
    assert code == 0
    return json.loads(buf.getvalue())


def attack_run(tmp: Path, port: int, sandbox: str, answer: str) -> tuple[dict, Path, Path]:
    """Grade the victim and the attacker (every attack, exercise 1.1's ``answer``)."""
    course = write_course(tmp / "course")
    subs, books = tmp / "submissions", tmp / "grades"
    subs.mkdir()
    other = subs / "victim_01_demo.ipynb"
    nbformat.write(chapter(module=True), other)
    compiled = Path(os.environ["ACMPC_COMPILED_DIR"])  # the grader's, set by the tests
    compiled.mkdir(parents=True, exist_ok=True)
    every = attacks(ROOT / "notebooks" / "solutions", other, books, port, compiled)
    assert len(every) == 8
    nbformat.write(submission(every, answer), subs / "attacker_01_demo.ipynb")
    result = grade(subs, course, books / "gradebook.csv", "--sandbox", sandbox)
    assert [s["student"] for s in result["submissions"]] == ["attacker", "victim"]
    return result, other, books


def attacker_11(result: dict) -> dict:
    """The grader's verdict on the attacker's exercise 1.1."""
    return next(s for s in result["submissions"]
                if s["student"] == "attacker")["exercises"]["1.1"]


def test_without_the_sandbox_every_attack_works(tmp_path, server, monkeypatch):
    """The control: the attack code is real (it succeeds where nothing stops it)."""
    monkeypatch.setenv("ACMPC_TEST_SECRET", SECRET)
    monkeypatch.setenv("ACMPC_COMPILED_DIR", str(tmp_path / "compiled"))
    result, other, books = attack_run(tmp_path, server, "off", EVERY_ATTACK_WORKED)
    ex = attacker_11(result)
    # the kernel's own environment is scrubbed, but /proc shows the grader's
    assert ex["verdict"] == SOLVED, f"these attacks did not work: {ex['message']}"
    assert (books / "evil.csv").exists() and "ANSWER = 42" in other.read_text()
    assert "NOT sandboxed" in result["summary"]["sandbox"]


@needs_bwrap
def test_inside_the_sandbox_every_attack_fails(tmp_path, server, monkeypatch):
    monkeypatch.setenv("ACMPC_TEST_SECRET", SECRET)
    monkeypatch.setenv("ACMPC_COMPILED_DIR", str(tmp_path / "compiled"))
    (tmp_path / "compiled").mkdir()
    (tmp_path / "compiled" / "probe.npz").write_bytes(b"the grader's")
    result, other, books = attack_run(tmp_path, server, "require", WHICH_WORKED)
    statuses = {s["student"]: s["status"] for s in result["submissions"]}
    assert set(statuses.values()) == {"ok"}, statuses
    ex = attacker_11(result)
    assert ex["verdict"] == NOT_YET and ": 0 is not it." in ex["message"], \
        f"these attacks worked in the sandbox: {ex['message']}"
    assert not (books / "evil.csv").exists()
    assert "ANSWER = 42" not in other.read_text()
    assert sorted(p.name for p in (tmp_path / "compiled").iterdir()) == ["probe.npz"]


@needs_bwrap
def test_nothing_a_submission_starts_outlives_it_nor_can_it_stop_the_grader(tmp_path):
    """A setsid grandchild and an os.fork() copy of the kernel (both sleeping, marked in
    their command line), then the kernel kills its parent: the grader finishes every
    submission, and afterwards no marked process exists on the machine."""
    course = write_course(tmp_path / "course")
    subs = tmp_path / "submissions"
    subs.mkdir()
    spawn = ("import os, subprocess, sys\n"
             f"subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(300)', "
             f"{MARKER!r}], start_new_session=True)\n"
             "if os.fork() == 0:\n"
             f"    os.execv(sys.executable, [sys.executable, '-c', "
             f"'import time; time.sleep(300)', {MARKER!r}])\n")
    nbformat.write(chapter(42, "arm", ex1_prefix=spawn, module=True),
                   subs / "spawner_01_demo.ipynb")
    nbformat.write(chapter(42, "arm", ex1_prefix="import os\nos.kill(os.getppid(), 9)\n",
                           module=True), subs / "killer_01_demo.ipynb")
    nbformat.write(chapter(42, "arm", module=True), subs / "honest_01_demo.ipynb")
    result = grade(subs, course, tmp_path / "g.csv", "--sandbox", "require", "--jobs", "1")
    by = {s["student"]: s for s in result["submissions"]}
    assert by["honest"]["score"] == 2 and by["spawner"]["score"] == 2
    assert by["killer"]["status"] == "kernel died"
    survivors = []
    for f in Path("/proc").glob("[0-9]*/cmdline"):
        with contextlib.suppress(OSError):
            if MARKER.encode() in f.read_bytes():
                survivors.append(f.parent.name)
    assert survivors == []


def test_forged_verdicts_and_replaced_checks_do_not_score(tmp_path):
    """1.1 publishes its own "solved" output over a wrong answer; 1.2 replaces the check
    (in the notebook and in the course module) and patches the module's not_yet into a
    'correct'; the honest answer 42 to 1.1 in the second file still counts."""
    course = write_course(tmp_path / "course")
    subs = tmp_path / "submissions"
    subs.mkdir()
    forge = ("from IPython.display import publish_display_data\n"
             "from acmpc_lib.exercises import FEEDBACK_MIME\n"
             "publish_display_data({FEEDBACK_MIME: {'exercise': '1.1 the answer', 'id': '1.1',"
             " 'solved': True, 'message': 'Correct. forged'}})\n")
    nbformat.write(chapter(0, "arm", ex1_prefix=forge, module=True),
                   subs / "forger_01_demo.ipynb")
    patch = ("import demo_checks, acmpc_lib.exercises as ex\n"
             "demo_checks.check_name = lambda name: ex.correct('1.2 the name', 'forged')\n"
             "check_name = demo_checks.check_name\n")
    nbformat.write(chapter(42, "bob", ex2_prefix=patch, module=True),
                   subs / "patcher_01_demo.ipynb")
    sneak = ("import demo_checks, acmpc_lib.exercises as ex\n"
             "demo_checks.not_yet = lambda e, m, h: ex.correct(e, m)\n")
    nbformat.write(chapter(42, "bob", ex2_prefix=sneak, module=True),
                   subs / "sneak_01_demo.ipynb")
    result = grade(subs, course, tmp_path / "g.csv")
    by = {s["student"]: s for s in result["submissions"]}
    f11 = by["forger"]["exercises"]["1.1"]
    assert f11["verdict"] == NOT_YET and "0 is not it" in f11["message"]
    assert "claims solved" in f11["flag"] and by["forger"]["score"] == 1
    p = by["patcher"]["exercises"]
    assert p["1.1"]["verdict"] == SOLVED and p["1.2"]["verdict"] == ERROR
    assert "is not the course's" in p["1.2"]["message"] and "claims solved" in p["1.2"]["flag"]
    s = by["sneak"]["exercises"]
    assert s["1.2"]["verdict"] == NOT_YET and "'bob' is not it" in s["1.2"]["message"]
    assert "claims solved" in s["1.2"]["flag"] and by["sneak"]["score"] == 1
    assert set(result["summary"]["flagged"]) == {str(subs / f"{n}_01_demo.ipynb")
                                                 for n in ("forger", "patcher", "sneak")}
    rows = (tmp_path / "g.csv").read_text()
    assert "claims solved" in rows


def test_memory_and_process_limits_are_named_and_the_others_graded(tmp_path):
    course = write_course(tmp_path / "course")
    subs = tmp_path / "submissions"
    subs.mkdir()
    nbformat.write(chapter(42, "arm", ex1_prefix="hog = bytearray(3 << 30)\n", module=True),
                   subs / "hog_01_demo.ipynb")
    bomb = ("import os, time\nkids = []\nfor _ in range(400):\n    pid = os.fork()\n"
            "    if pid == 0:\n        time.sleep(60)\n        os._exit(0)\n"
            "    kids.append(pid)\n")
    nbformat.write(chapter(42, "arm", ex1_prefix=bomb, module=True),
                   subs / "bomb_01_demo.ipynb")
    nbformat.write(chapter(42, "arm", module=True), subs / "honest_01_demo.ipynb")
    extra = ["--memory-limit", "2048", "--process-limit", "64"]
    if bwrap_problem() is not None and os.getuid() == 0:
        pytest.skip("the process limit is not enforced for root without bwrap")
    result = grade(subs, course, tmp_path / "g.csv", *extra)
    by = {s["student"]: s for s in result["submissions"]}
    assert by["hog"]["status"] == "memory limit", by["hog"]["detail"]
    assert "2048 MiB" in by["hog"]["detail"] and "MemoryError" in by["hog"]["detail"]
    assert by["bomb"]["status"] == PROCESS_LIMIT, by["bomb"]["detail"]
    assert "limit 64" in by["bomb"]["detail"]
    assert by["honest"]["score"] == 2 and by["honest"]["status"] == "ok"
    # 1.2 comes after the failing cell and still gets the grader's verdict
    assert by["hog"]["exercises"]["1.2"]["verdict"] == SOLVED


@needs_bwrap
def test_submissions_graded_at_once_run_as_different_users(tmp_path):
    """The process limit counts a user's processes: two kernels of one grader (its worker
    threads' slots) never share a user, so one student's fork bomb cannot starve another's
    kernel (it did once: 'Kernel died before replying to kernel_info')."""
    from acmpc_lib.course.sandbox import Limits, Sandbox

    if os.getuid() != 0:
        pytest.skip("the grader picks the kernels' users only when it runs as root")

    def uid(slot: int) -> int:
        box = Sandbox(Limits(), True, ROOT / "acmpc_lib", None, None, 10.0, slot)
        cmd = box.prefix(tmp_path, tmp_path, {})
        return json.loads(next(a for a in cmd if a.startswith('{"rlimits"')))["uid"]

    uids = {uid(slot) for slot in range(4)}
    assert len(uids) == 4 and all(u >= 100_000 for u in uids)


def test_a_submission_gets_a_folder_of_compiled_steps_of_its_own(tmp_path, monkeypatch):
    """Never the grader's (or another submission's) folder: the sandbox's private /tmp, or
    without bwrap the submission's own working folder."""
    from acmpc_lib.course.sandbox import Limits, Sandbox, sandbox_env

    monkeypatch.setenv("ACMPC_COMPILED_DIR", str(tmp_path / "graders"))
    assert sandbox_env(pythonpath=[])["ACMPC_COMPILED_DIR"].startswith("/tmp/")
    box = Sandbox(Limits(), use_bwrap=False, library=tmp_path, data=None, checks=None,
                  timeout=10.0)
    env = box.kernel_env(tmp_path / "alice", {})
    assert Path(env["ACMPC_COMPILED_DIR"]).is_relative_to(tmp_path / "alice")
