"""Run every fuzz case of ``fuzz_cases.py`` as a subprocess and count the outcomes.

    python tests/cli/fuzz_runner.py [--root DIR] [--jobs 2] [--timeout 10] [--out FILE.json]

``--root`` is the source tree whose ``acmpc_lib`` is run (``PYTHONPATH=DIR``; default this
repository), so the same enumeration measures an older checkout. Each case is classified

* ``clean``: exit 2, exactly one stderr line, no traceback, within the timeout;
* ``traceback``: a traceback on stderr, or an exit code other than 0/2 (a crash);
* ``hang``: still running after the timeout (killed);
* ``garbage``: a hand-out case that deleted a file of the fuzz's victim course or unrelated
  folder (whatever its exit code); exit 0 but not exactly one JSON object with finite
  numbers and a ``<key>_reason`` beside every ``null``, or exit 0 for a value that must be
  rejected (the input was ignored or silently changed);
* ``ok``: exit 0 with a good JSON object for a valid value;
* ``unclean``: exit 2 but several stderr lines (usage dumps, warnings);
* ``rejected_valid``: a clean error for a value listed as valid (reported, counted apart).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import fuzz_cases  # noqa: E402


def _strict_json(text: str):
    def bad(name):
        raise ValueError(f"non-finite JSON constant {name}")
    return json.loads(text, parse_constant=bad)


def null_paths(obj, path: str = "", explained: bool = False) -> set[str]:
    """Paths (``a.b``, ``a.l[]``) of ``null`` values without their reason: a ``null`` under
    key ``k`` needs a ``k_reason`` string beside it (a list or object whose own entries are
    ``null``, e.g. ``{"mean": null, "std": null}`` over seeds: beside it); a ``k_reason`` may
    itself be ``null`` only while ``k`` has a value. ``explained``: ``obj`` has its reason."""
    out: set[str] = set()
    if isinstance(obj, dict):
        for k, v in obj.items():
            here = f"{path}.{k}"
            if isinstance(k, str) and k.endswith("_reason"):
                base = k.removesuffix("_reason")
                if v is None and obj.get(base) is None:
                    out.add(here)
                elif v is not None and not isinstance(v, str):
                    out.add(here + " (not a string)")
                continue
            has_reason = isinstance(obj.get(f"{k}_reason"), str)
            if v is None:
                if not (has_reason or explained):
                    out.add(here)
            elif isinstance(v, list):
                out |= _list_nulls(v, here, has_reason)
            else:
                out |= null_paths(v, here, has_reason)
    elif isinstance(obj, list):
        out |= _list_nulls(obj, path, False)
    return out


def _list_nulls(items: list, path: str, explained: bool) -> set[str]:
    out: set[str] = set()
    for v in items:
        if v is None:
            if not explained:
                out.add(f"{path}[]")
        else:
            out |= null_paths(v, f"{path}[]")
    return out


def number_paths(obj, path: str = "") -> set[str]:
    """Paths of every number (finite by construction of strict JSON)."""
    out: set[str] = set()
    if isinstance(obj, dict):
        for k, v in obj.items():
            out |= number_paths(v, f"{path}.{k}")
    elif isinstance(obj, list):
        for v in obj:
            out |= number_paths(v, f"{path}[]")
    elif isinstance(obj, int | float) and not isinstance(obj, bool):
        if isinstance(obj, float) and not math.isfinite(obj):
            raise ValueError("non-finite number")
        out.add(path)
    return out


def judge_success(stdout: str) -> str | None:
    """``None`` if ``stdout`` is exactly one JSON object with finite numbers and a reason
    beside every ``null``, else what is wrong."""
    lines = [ln for ln in stdout.splitlines() if ln.strip()]
    if len(lines) != 1:
        return f"{len(lines)} stdout lines"
    try:
        obj = _strict_json(lines[0])
        number_paths(obj)
    except ValueError as exc:
        return f"bad JSON: {exc}"
    if not isinstance(obj, dict):
        return "not a JSON object"
    nulls = null_paths(obj)
    if nulls:
        return f"null without its <name>_reason: {sorted(nulls)[:4]}"
    return None


def classify(rc: int | None, stdout: str, stderr: str, ok: bool | None) -> tuple[str, str]:
    """(category, detail) of one finished (``rc``) or killed (``rc is None``) run."""
    if rc is None:
        return "hang", "timeout"
    err_lines = [ln for ln in stderr.splitlines() if ln.strip()]
    if "Traceback (most recent call last)" in stderr or rc not in (0, 2):
        last = err_lines[-1] if err_lines else ""
        return "traceback", f"rc={rc}: {last[:160]}"
    if rc == 2:
        if len(err_lines) != 1:
            return "unclean", f"{len(err_lines)} stderr lines"
        if ok is True:
            return "rejected_valid", err_lines[0][:160]
        return "clean", err_lines[0][:160]
    problem = judge_success(stdout)
    if problem:
        return "garbage", problem
    if ok is False:
        return "garbage", "exit 0 for a value that must be rejected"
    return "ok", ""


def run_one(argv: list[str], root: str, timeout: float) -> tuple[int | None, str, str, float]:
    env = dict(os.environ, PYTHONPATH=root, PYTHONWARNINGS="ignore")
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "acmpc_lib", *argv], cwd=root, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
        rc: int | None = proc.returncode
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, 9)  # the whole group: joblib/loky workers too
        out, err = proc.communicate()
        rc = None
    return rc, out, err, time.perf_counter() - start


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default=str(HERE.parents[1]))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--timeout", type=float, default=10.0)
    ap.add_argument("--only", default=None, help="run only case ids containing this")
    ap.add_argument("--out", default=None, help="write every case's outcome as JSON here")
    a = ap.parse_args()
    fuzz_cases.ensure_tiny_notebooks()
    root = str(Path(a.root).resolve())
    cases = [c for c in fuzz_cases.cases() if a.only is None or a.only in c.id]

    teacher = threading.Lock()  # hand-out cases one at a time: each checks the victims

    def work(case):
        if case.cmd != "handout":
            rc, out, err, secs = run_one(case.argv, root, a.timeout)
            cat, detail = classify(rc, out, err, case.ok)
        else:
            with teacher:
                rc, out, err, secs = run_one(case.argv, root, a.timeout)
                cat, detail = classify(rc, out, err, case.ok)
                gone = fuzz_cases.victim_intact()
                if gone:  # whatever the exit code: it deleted what it did not write
                    cat, detail = "garbage", f"rc={rc}, deleted {gone[:2]}"
                    fuzz_cases.ensure_tiny_notebooks()  # put the victims back
        return {"id": case.id, "argv": case.argv, "expect_ok": case.ok, "category": cat,
                "detail": detail, "seconds": round(secs, 2)}

    with ThreadPoolExecutor(max_workers=a.jobs) as pool:
        results = list(pool.map(work, cases))
    counts: dict[str, int] = {}
    for r in results:
        counts[r["category"]] = counts.get(r["category"], 0) + 1
        if r["category"] not in ("clean", "ok"):
            print(f"{r['category']:>14}  {r['id']:<36} {r['seconds']:6.1f} s  {r['detail']}")
    print(json.dumps({"tried": len(results), **dict(sorted(counts.items()))}))
    if a.out:
        Path(a.out).write_text(json.dumps({"counts": counts, "cases": results}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
