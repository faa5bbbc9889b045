"""CasADi code generation and the compiled-problem cache.

All functions of a problem (every model's dynamics, NLS residual and constraint functions in
acados' calling convention) go into ONE C file, compiled with gcc into ONE shared object per
problem. Each casadi function ``F`` gets a wrapper ``F_cfmpc`` with the ``void *mem`` signature
acados' external functions expect (casadi >= 3.6 generates ``int mem``).

Cache: ``<cache_dir>/<problem>-<key>.so`` (and the ``.c`` next to it), where key is a SHA-256 of
the generated C, the compiler's version and flags and the glue ABI. An unchanged problem is
never recompiled, also across processes; a build compiles to a unique temporary name and
renames it into place (atomic on POSIX), so concurrent builds cannot corrupt the cache.
The first build prints one line with its time to stderr. cache_dir defaults to
``$CFMPC_CACHE_DIR`` or ``~/.cache/cfmpc`` (never the package tree).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import casadi as ca

from cfmpc.errors import SolverError
from cfmpc.ocp.problem import Problem
from cfmpc.solver import _native

__all__ = ["FUN_KINDS", "CompiledProblem", "default_cache_dir", "generate_c", "build",
           "build_function"]

FUN_KINDS = _native.FUN_KINDS

DEFAULT_CFLAGS = ("-O2",)


@dataclass(frozen=True)
class CompiledProblem:
    """A problem's shared object: path, cache key, symbol names per model (FUN_KINDS order,
    "" where absent), and the build time in s (None when it came from the cache)."""

    path: Path
    key: str
    fun_names: dict[str, tuple[str, ...]]
    build_time: float | None


def default_cache_dir() -> Path:
    """``$CFMPC_CACHE_DIR`` or ``~/.cache/cfmpc``."""
    env = os.environ.get("CFMPC_CACHE_DIR")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "cfmpc"


@lru_cache(maxsize=8)
def _compiler_id(cc: str) -> str:
    try:
        out = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError) as exc:
        raise SolverError(f"C compiler '{cc}' is not usable: {exc}") from None
    if out.returncode != 0:
        raise SolverError(f"C compiler '{cc}' is not usable: {out.stderr.strip()[:200]}")
    return out.stdout.splitlines()[0] if out.stdout else cc


def generate_c(problem: Problem, cost_form: str = "external"
               ) -> tuple[str, dict[str, tuple[str, ...]]]:
    """The C source of all the problem's functions (cost form: see
    :meth:`cfmpc.ocp.StageModel.functions`), and their symbol names per model."""
    funs = problem.functions(cost_form)
    cg = ca.CodeGenerator(f"cfmpc_{problem.name}.c", {"casadi_int": "int", "with_header": False})
    names: dict[str, tuple[str, ...]] = {}
    wrapped: list[str] = []
    for model_name, fdict in funs.items():
        row = []
        for kind in FUN_KINDS:
            f = fdict.get(kind)
            if f is None:
                row.append("")
                continue
            cg.add(f)
            row.append(f.name())
            wrapped.append(f.name())
        names[model_name] = tuple(row)
    code = cg.dump()
    lines = [code, "", "/* cfmpc: acados-compatible entry points (void *mem) */"]
    for fn in wrapped:
        lines.append(
            f"CASADI_SYMBOL_EXPORT int {fn}_cfmpc(const casadi_real** arg, casadi_real** res, "
            f"casadi_int* iw, casadi_real* w, void* mem) {{ (void)mem; "
            f"return {fn}(arg, res, iw, w, 0); }}"
        )
    return "\n".join(lines) + "\n", names


def build(
    problem: Problem,
    cache_dir: str | os.PathLike[str] | None = None,
    *,
    cc: str = "gcc",
    cflags: tuple[str, ...] = DEFAULT_CFLAGS,
    cost_form: str = "external",
) -> CompiledProblem:
    """Generate, hash and (only when not cached) compile the problem's shared object
    (cost_form: :attr:`cfmpc.solver.SolverOptions.cost_form`, part of the object)."""
    code, names = generate_c(problem, cost_form)
    path, key, dt = _compile_cached(f"problem '{problem.name}'", problem.name, code, cache_dir,
                                    cc, cflags)
    return CompiledProblem(path, key, names, dt)


def build_function(
    f: ca.Function,
    cache_dir: str | os.PathLike[str] | None = None,
    *,
    cc: str = "gcc",
    cflags: tuple[str, ...] = DEFAULT_CFLAGS,
) -> Path:
    """The cached shared object of one CasADi function (symbol ``f.name()``, casadi's calling
    convention with ``int`` indices), compiled only when its generated C is new."""
    cg = ca.CodeGenerator(f"cfmpc_{f.name()}.c", {"casadi_int": "int", "with_header": False})
    cg.add(f)
    return _compile_cached(f"function '{f.name()}'", f.name(), cg.dump(), cache_dir, cc,
                           cflags)[0]


def _compile_cached(what: str, name: str, code: str,
                    cache_dir: str | os.PathLike[str] | None, cc: str,
                    cflags: tuple[str, ...]) -> tuple[Path, str, float | None]:
    """(path, key, build time in s or None when cached) of ``code`` compiled as
    ``<cache_dir>/<name>-<key>.so``; what: the thing compiled, for messages."""
    flags = tuple(cflags) + ("-fPIC", "-shared")
    try:
        compiler = _compiler_id(cc)
    except SolverError as exc:
        raise SolverError(f"{what}: {exc}") from None
    h = hashlib.sha256()
    for part in (code, compiler, " ".join(flags), str(_native._GLUE_ABI_VERSION)):
        h.update(part.encode())
        h.update(b"\0")
    key = h.hexdigest()[:20]
    root = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SolverError(f"{what}: cannot create cache dir {root}: {exc}") from None
    so_path = root / f"{name}-{key}.so"
    if so_path.exists():
        return so_path, key, None

    t0 = time.perf_counter()
    fd, tmp_c = tempfile.mkstemp(prefix=f".{name}-{key}-", suffix=".c", dir=root)
    tmp_so = tmp_c[:-2] + ".so"
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(code)
        cmd = [cc, *flags, "-o", tmp_so, tmp_c, "-lm"]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True)
        except OSError as exc:
            raise SolverError(f"{what}: cannot run '{cc}': {exc}") from None
        if proc.returncode != 0:
            tail = "\n".join(proc.stderr.strip().splitlines()[-15:])
            raise SolverError(f"{what}: compiling the generated code failed:\n{tail}")
        os.replace(tmp_so, so_path)
        os.replace(tmp_c, so_path.with_suffix(".c"))
    finally:
        for leftover in (tmp_c, tmp_so):
            try:
                os.unlink(leftover)
            except FileNotFoundError:
                pass
    dt = time.perf_counter() - t0
    print(f"cfmpc: compiled {what} in {dt:.2f} s -> {so_path}", file=sys.stderr)
    return so_path, key, dt
