"""``acmpc bench --json --only nmpc``: the ``nmpc_step_ms`` field (shape only, never a time)."""

from __future__ import annotations

import json

from acmpc_lib.cli import main


def test_bench_json_has_nmpc_step_times(capsys):
    assert main(["bench", "--json", "--only", "nmpc", "--horizons", "1,3"]) == 0
    out = json.loads(capsys.readouterr().out)
    nm = out["nmpc_step_ms"]
    assert nm["H"] == [1, 3]
    for key in ("median", "p99", "acmpc_median"):
        assert len(nm[key]) == 2 and all(v > 0 for v in nm[key])
    assert all(p >= m for p, m in zip(nm["p99"], nm["median"], strict=True))
    assert nm["fallbacks"] == [0, 0]
    assert out["step"] is None  # sections not asked for stay null
