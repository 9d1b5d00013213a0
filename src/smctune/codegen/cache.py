"""The on-disk cache of generated modules, keyed on what is compiled.

Three keys, so that a cached load reads no generator, and a change that
compiles to the same code recompiles nothing:

1. the *declaration key*, a digest of the code the text is generated from
   (the generator's, the definition's, package versions), finds the other two
   through an index entry ``<cache>/generated/index/<name>_<key>``;
2. the *compiled key*, a digest of the generated text as written and of the
   code it runs with (the helpers a kernel inlines): what a docs table's
   provenance records of a kernel (:mod:`smctune.analysis.provenance`);
3. the *file key*, the same digest of the text's :func:`code_of` (no comments,
   no docstrings), names the module file
   ``<cache>/generated/smctune_gen_<file key>.py``.  Texts that differ only in
   their docstrings share one file and its machine code: the kernels of
   ``lqr`` in either form and of ``sf`` (all u = -K x) name their pair in the
   docstring alone, so a plant's linear kernels are compiled once.  The file
   holds the text of whichever declaration wrote it first.

A file is written once and never rewritten: numba keeps its compiled code
beside the file (``__pycache__``), keyed on the file's timestamp, so a
second process, or a second test session, loads machine code.  When a
declaration key misses (its code changed), the text is generated again; if
it and its helpers compile to the same code as before, the file is already
there and nothing is compiled.

Code is digested as its syntax tree without docstrings (:func:`code_of`):
comments, docstrings and layout change no file key.

The folder is ``$SMCTUNE_CACHE_DIR``, else ``$XDG_CACHE_HOME/smctune``, else
``~/.cache/smctune``.  Files are written atomically, so processes that
generate the same module at once do not see a torn file; and a process that
compiles a module holds its lock (:func:`compile_lock`), so that another
process wanting the same machine code (a second worker, a second test
session) waits and loads it instead of compiling it too.
"""

from __future__ import annotations

import ast
import contextlib
import fcntl
import hashlib
import importlib.util
import inspect
import os
import sys
from collections.abc import Callable, Iterable, Sequence
from importlib import metadata
from pathlib import Path
from types import ModuleType

from smctune.io import write_text

# Bump when generated code changes in a way the digested sources do not show.
GENERATOR_VERSION = 2


def cache_root() -> Path:
    """The cache folder (created on first use)."""
    if os.environ.get("SMCTUNE_CACHE_DIR"):
        return Path(os.environ["SMCTUNE_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "smctune"


def code_of(source: str) -> str:
    """What Python compiles of ``source``: its syntax tree, without docstrings, as text.

    Comments, blank lines, formatting and docstrings do not change the result;
    any change to a statement or an expression does.
    """
    tree = ast.parse(source)
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            first = body[0] if body else None
            if (
                isinstance(first, ast.Expr)
                and isinstance(first.value, ast.Constant)
                and isinstance(first.value.value, str)
            ):
                node.body = body[1:]  # only dumped, never compiled: may be empty
    return ast.dump(tree)


# The memo of code_digest, by the sha256 of a source text; bump when code_of changes.
_CODE_MEMO = "code-1"


def code_digest(source: str) -> str:
    """The sha256 of :func:`code_of` ``source``, remembered in the cache by the text's own.

    Parsing every file a key covers costs about half a second a process; a
    remembered digest is a file read.
    """
    memo = cache_root() / _CODE_MEMO / hashlib.sha256(source.encode("utf-8")).hexdigest()
    try:
        known = memo.read_text(encoding="utf-8").strip()
    except OSError:
        known = ""
    if len(known) == 64:
        return known
    code = hashlib.sha256(code_of(source).encode("utf-8")).hexdigest()
    write_text(memo, code + "\n", durable=False)
    return code


def package_code(*packages: str) -> list[str]:
    """:func:`code_digest` of every ``.py`` file of the named packages (or modules), with its
    name, in a fixed order.
    """
    texts = []
    for name in packages:
        spec = importlib.util.find_spec(name)
        if spec is None or spec.origin is None:
            raise ImportError(f"cannot find {name!r}")
        origin = Path(spec.origin)
        files = sorted(origin.parent.rglob("*.py")) if origin.name == "__init__.py" else [origin]
        texts += [f"{f.name}\n{code_digest(f.read_text(encoding='utf-8'))}" for f in files]
    return texts


def function_code(*functions: Callable) -> list[str]:
    """:func:`code_digest` of each function's own source (not its module's), with its name."""
    return [f"{f.__qualname__}\n{code_digest(inspect.getsource(f))}" for f in functions]


def versions(*distributions: str) -> list[str]:
    """``name==version`` of installed distributions (``absent`` when not installed)."""
    out = []
    for dist in distributions:
        try:
            out.append(f"{dist}=={metadata.version(dist)}")
        except metadata.PackageNotFoundError:
            out.append(f"{dist}==absent")
    return out


def digest(parts: Iterable[str]) -> str:
    """A short hex digest of ``parts`` (with the generator version)."""
    h = hashlib.sha256(f"generator {GENERATOR_VERSION}\n".encode())
    for part in parts:
        h.update(part.encode("utf-8"))
        h.update(b"\0")
    return h.hexdigest()[:16]


@contextlib.contextmanager
def compile_lock(module: ModuleType):
    """Hold the lock of a generated ``module`` (a file beside it), blocking until it is free.

    Taken around a process's first call of the module's compiled code: the
    call compiles it, or loads what the process that held the lock before
    compiled.  The operating system releases the lock of a process that dies.
    """
    with open(Path(module.__file__).with_suffix(".lock"), "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _keys(
    name: str, key: str, build: Callable[[], str], runs_with: Sequence[str]
) -> tuple[str, Path]:
    """The compiled key and the module file of the generated module ``name`` for the
    declaration ``key``: found through the index, or made by generating the text
    (``build``), which is then written to its file if no text of the same code was.
    """
    root = cache_root() / "generated"
    entry = root / "index" / f"{name}_{key}"
    known = entry.read_text(encoding="utf-8").split() if entry.exists() else []
    if len(known) == 2:  # an entry of an older form (one key) is a miss
        path = root / f"smctune_gen_{known[1]}.py"
        if path.exists():
            return known[0], path
    text = build()
    compiled = digest([text, *runs_with])
    file_key = digest([code_of(text), *runs_with])
    path = root / f"smctune_gen_{file_key}.py"
    if not path.exists():  # never rewritten: numba's cache keys on the file's timestamp
        write_text(path, text, durable=False)
    write_text(entry, f"{compiled} {file_key}\n", durable=False)
    return compiled, path


def compiled_key(
    name: str, key: str, build: Callable[[], str], runs_with: Sequence[str] = ()
) -> str:
    """The compiled key of the generated module ``name`` for the declaration ``key``.

    Found through the index, or made by generating the text (``build``), which
    is then written to its file; nothing is imported or compiled.  Arguments
    as :func:`load_generated`'s.
    """
    return _keys(name, key, build, runs_with)[0]


def load_generated(
    name: str, key: str, build: Callable[[], str], runs_with: Sequence[str] = ()
) -> ModuleType:
    """Import the generated module ``name`` for the declaration ``key``, generating it if needed.

    Parameters
    ----------
    name : str
        A Python identifier naming what is generated (e.g. ``kernel_dipc_asmc``): it
        names the index entry; the file is named by its code, and may be shared.
    key : str
        The declaration key: :func:`digest` of everything the text is generated
        from, ``runs_with`` included.
    build : callable returning str
        Makes the module's source; called only when ``key`` is not indexed.
    runs_with : sequence of str
        The code the generated module is compiled with (e.g. :func:`package_code`
        of the helpers a kernel inlines); with the text, it makes the compiled
        and the file keys.
    """
    path = _keys(name, key, build, runs_with)[1]
    modname = path.stem
    if modname in sys.modules:
        return sys.modules[modname]
    spec = importlib.util.spec_from_file_location(modname, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[modname] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[modname]
        raise
    return module
