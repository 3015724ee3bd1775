"""Measuring the library against the tools a user would pick instead (issue 8).

* :mod:`~acmpc_lib.bench.timing`: medians of repeated wall-clock measurements.
* :mod:`~acmpc_lib.bench.ocp_peers`: the offline task (5.5) posed for CasADi + IPOPT and for
  rai's KOMO (package ``robotic``), both optional; a missing peer is reported, not an error.
* :mod:`~acmpc_lib.bench.suite`: wall time of every notebook under ``pytest --nbval-lax``.

The scripts in ``benchmarks/`` and ``acmpc bench`` print what these modules measure. Nothing
here is used by the controller itself.
"""
