"""Compiled cvxpy step problems kept on disk, so another process need not compile them again.

Compiling one step structure with cvxpy (``get_problem_data``, then
:class:`~acmpc_lib.mpc.backends.CompiledMaps`) takes 20-100 ms, and a study builds dozens of
them in every process: a scenario's parallel jobs, each notebook kernel, each CLI call. A
:class:`CompiledStore` writes the compiled maps of each structure into a folder the caller
names (one ``.npz`` file per structure: plain arrays packed into four, no pickle) and reads
them back there. A step whose maps come from the file builds no cvxpy problem at all (it is
built on first use, e.g. by ``solve_reference``), so a process that reads every structure it
needs never imports cvxpy.

**What a file holds and when it is used.** The maps are a function of the step's structure
(:attr:`~acmpc_lib.mpc.step_qp.StepStructure.key`: the problem's signature, the step length,
which terms sit in which slot, the separator's size) and of the code that builds and
compiles the problem. A file's name is a SHA-256 of

* the structure's key,
* the source text of the modules that turn a structure into maps
  (``acmpc_lib/mpc/backends.py``, ``step_qp.py``, ``controller.py``, this module),
* the versions of cvxpy, numpy, scipy and clarabel,

so a file is only ever read by the code and libraries that wrote it; any change to one of
them reads other names and compiles anew (old files are left where they are: delete the
folder to reclaim the space). A step with a student's ``extra_cost`` is never stored (its
maps depend on code the key does not see). A file that cannot be read or does not fit the
step is compiled anew and replaced, with a :class:`~acmpc_lib.errors.CompiledStoreWarning`.
Files are written to a temporary name and renamed, so processes sharing a folder never read
half a file. The maps read back are the arrays that were written, so a run gives the same
numbers, bit for bit, whether it compiled or read them (``tests/mpc/test_store.py``).
"""

from __future__ import annotations

import hashlib
import os
import sys
import tempfile
import warnings
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from acmpc_lib.errors import CompiledStoreWarning, ProblemDefinitionError
from acmpc_lib.mpc.backends import CompiledMaps, CvxpyStep

#: the file format; part of every name (a new format never reads an old file)
FORMAT = "acmpc-compiled-maps-2"
#: the modules whose source decides what a structure compiles to
_SOURCES = ("backends.py", "step_qp.py", "controller.py", "store.py")
#: the packages whose versions decide it
_PACKAGES = ("cvxpy", "numpy", "scipy", "clarabel")


def _version(package: str) -> str:
    """The installed version of ``package``: its ``__version__`` when it is already
    imported (numpy, scipy and clarabel are, by the back-ends), else from its metadata
    (cvxpy, which a process that reads every step it needs never imports). The metadata
    route parses the whole METADATA file (numpy's and scipy's carry their licences),
    2-3 ms a package, and a study makes a new store each time it is called."""
    module = sys.modules.get(package)
    version = getattr(module, "__version__", None)
    return version if isinstance(version, str) else metadata.version(package)


def _code_tag() -> str:
    """SHA-256 of the format, the library's step-building sources and the libraries'
    versions (see the module docstring)."""
    h = hashlib.sha256(FORMAT.encode())
    for name in _SOURCES:
        h.update((Path(__file__).parent / name).read_bytes())
    for package in _PACKAGES:  # the installed versions, without importing cvxpy
        h.update(f"|{package}={_version(package)}".encode())
    return h.hexdigest()


#: the environment variable naming the studies' default folder (empty: no folder)
ENV = "ACMPC_COMPILED_DIR"
#: the environment variable naming folders that are only read (``os.pathsep`` between them)
READ_ENV = "ACMPC_COMPILED_READ"


def default_directory() -> Path | None:
    """The folder a study uses when its caller names none: ``$ACMPC_COMPILED_DIR`` (set
    but empty: none, compile in every process), else ``$XDG_CACHE_HOME/acmpc/compiled``,
    else ``~/.cache/acmpc/compiled``."""
    value = os.environ.get(ENV)
    if value is not None:
        return Path(value).expanduser() if value.strip() else None
    cache = os.environ.get("XDG_CACHE_HOME", "").strip()
    return (Path(cache) if cache else Path.home() / ".cache") / "acmpc" / "compiled"


def default_read_only() -> tuple[Path, ...]:
    """Folders a study also reads, never writes: ``$ACMPC_COMPILED_READ`` (the grader
    hands its own folder, read-only, to each submission's sandbox)."""
    return tuple(Path(p) for p in os.environ.get(READ_ENV, "").split(os.pathsep) if p.strip())


def pack(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Many small scalars and vectors as four arrays (``names``, ``index``, ``ints``,
    ``floats``): reading an ``.npz`` costs a header per array, and a structure has about
    fifty."""
    names, index, ints, floats = [], [], [], []
    for name, array in arrays.items():
        array = np.asarray(array)
        if array.ndim > 1:
            raise ValueError(f"{name}: pack takes scalars and vectors")
        value = array.ravel()
        is_float = value.dtype.kind == "f"
        (floats if is_float else ints).append(value.astype(np.float64 if is_float else np.int64))
        names.append(name)
        index.append((int(is_float), value.size, array.ndim))
    return {"names": np.array(names), "index": np.array(index, np.int64).reshape(-1, 3),
            "ints": np.concatenate(ints or [np.zeros(0, np.int64)]),
            "floats": np.concatenate(floats or [np.zeros(0)])}


def unpack(packed: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The arrays :func:`pack` was given, as int64 or float64 scalars and vectors
    (``ValueError`` if the file is not a packed one)."""
    if set(packed) != {"names", "index", "ints", "floats"}:
        raise ValueError(f"not a packed file of compiled maps: {sorted(packed)}")
    out, pos = {}, [0, 0]
    sources = (packed["ints"], packed["floats"])
    for name, (is_float, size, ndim) in zip(packed["names"], packed["index"], strict=True):
        value = sources[is_float][pos[is_float]:pos[is_float] + size]
        if value.size != size:
            raise ValueError(f"the packed array {name} is cut short")
        pos[is_float] += size
        out[str(name)] = value.reshape(()) if ndim == 0 else value
    return out


@dataclass
class CompiledStore:
    """A folder of compiled step maps (module docstring); owned and named by the caller.

    Attributes
    ----------
    directory: the folder (created if missing; must be writable).
    also_read: folders whose files are read when ``directory`` has none, never written or
        replaced (a folder another user filled, e.g. the grader's for a submission).
    counts: ``{"loaded", "compiled", "saved", "rejected", "unwritten"}``: maps read from
        the folder, compiled here, written, files that could not be used and maps that could
        not be written (each of the last two also a warning).
    """

    directory: Path
    also_read: tuple[Path, ...] = ()
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(
        ("loaded", "compiled", "saved", "rejected", "unwritten"), 0))
    _tag: str | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.directory, str | os.PathLike):
            raise ProblemDefinitionError(
                f"the store's directory must be a path, got {type(self.directory).__name__}.",
                term="directory", hint="e.g. CompiledSteps(directory='~/.cache/acmpc').")
        self.directory = Path(self.directory).expanduser()
        self.also_read = tuple(Path(p).expanduser() for p in self.also_read)
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            probe = tempfile.NamedTemporaryFile(dir=self.directory, suffix=".probe")
            probe.close()
        except OSError as exc:
            raise ProblemDefinitionError(
                f"cannot write compiled steps into {self.directory}: {exc.strerror or exc}.",
                term="directory", hint="name a folder you can write, or leave directory "
                "out (compile in every process).") from None

    def path(self, step: CvxpyStep) -> Path:
        """The file of ``step``'s structure."""
        if self._tag is None:
            self._tag = _code_tag()
        key = hashlib.sha256(f"{self._tag}|{step.structure.key!r}".encode()).hexdigest()
        return self.directory / f"{key[:32]}.npz"

    def load(self, step: CvxpyStep) -> CompiledMaps | None:
        """The stored maps of ``step``'s structure from ``directory``, else from the first of
        ``also_read`` that has them, or ``None`` (not stored, or unusable: then counted in
        ``rejected`` and warned about)."""
        name = self.path(step).name
        for folder in (self.directory, *self.also_read):
            path = folder / name
            try:
                with np.load(path, allow_pickle=False) as data:
                    arrays = unpack({key: data[key] for key in data.files})
                maps = CompiledMaps.from_arrays(step, arrays)
            except FileNotFoundError:
                continue
            except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
                self.counts["rejected"] += 1
                what = ("compiling it again and replacing the file" if folder == self.directory
                        else "not using it (that folder is only read)")
                warnings.warn(CompiledStoreWarning(
                    f"the compiled step {name} in {folder} cannot be used "
                    f"({type(exc).__name__}: {exc}); {what}."), stacklevel=4)
                continue
            self.counts["loaded"] += 1
            return maps
        return None

    def save(self, step: CvxpyStep, maps: CompiledMaps) -> None:
        """Write ``maps`` (not when they cannot be written as arrays; see
        :meth:`~acmpc_lib.mpc.backends.CompiledMaps.arrays`)."""
        arrays = maps.arrays()
        if arrays is None:
            return
        path = self.path(step)
        try:  # a copy on another machine (a Dask worker) may not have the folder yet
            self.directory.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=self.directory, suffix=".tmp")
        except OSError as exc:
            self.counts["unwritten"] += 1
            warnings.warn(CompiledStoreWarning(
                f"cannot write the compiled step {path.name} into {self.directory} "
                f"({exc.strerror or exc}); it stays in this process only."), stacklevel=4)
            return
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(f, **pack(arrays))
            # readable by other users (mkstemp makes it private): the grader hands its folder
            # to the submissions' kernels, which run as users of their own
            os.chmod(tmp, 0o644)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        self.counts["saved"] += 1

    def maps(self, step: CvxpyStep, prepare: Callable[[], None] | None = None
             ) -> CompiledMaps:
        """``step``'s maps: read from the folder, else compiled (after ``prepare()``, which
        sets the Parameters' values cvxpy compiles with) and written."""
        maps = self.load(step)
        if maps is None:
            if prepare is not None:
                prepare()
            maps = CompiledMaps(step)
            self.counts["compiled"] += 1
            self.save(step, maps)
        return maps

    def __getstate__(self) -> dict[str, Any]:  # a copy sent to a worker counts its own
        return {"directory": self.directory, "also_read": self.also_read, "_tag": self._tag,
                "counts": dict.fromkeys(self.counts, 0)}
