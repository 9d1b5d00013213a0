"""Code generation: printers, hoisting, the cache, determinism."""

import os
import subprocess
import sys

import numpy as np
import pytest
import sympy as sp

from conftest import ROOT
from smctune.codegen import cache
from smctune.codegen.printers import KernelPrinter, ReferencePrinter
from smctune.codegen.program import hoist, straight_line

x, y, k, g = sp.symbols("x y k g", real=True)


def test_printers_write_products_and_floats():
    R, K = ReferencePrinter(), KernelPrinter()
    assert R.doprint(x**2) == "((x)*(x))"
    assert R.doprint(1 / x**3) == "(1.0/((x)*(x)*(x)))"
    assert R.doprint(sp.Rational(1, 4) * x).replace("(", "").replace(")", "") == "0.25*x"
    assert K.doprint(sp.sqrt(x)) == "math.sqrt(x)"
    assert K.doprint(sp.sign(x) + sp.Abs(y)) in ("(sign(x) + abs(y))", "(abs(y) + sign(x))")
    # Sums of products fuse: fma(a, b, acc) = a*b + acc with one rounding.
    assert K.doprint(x * y + k) == "fma(x, y, k)"
    assert K.doprint(-x * y - k) == "fma(-x, y, -k)"
    assert R.doprint(sp.exp(-x)) == "np.exp(-x)"
    assert K.doprint(sp.exp(-x)) == "exp(-x)"
    with pytest.raises(ValueError, match="not a function of KernelPrinter"):
        K.doprint(sp.sin(x))


def test_printed_code_evaluates_like_sympy(rng):
    from smctune.simulate.compiled import _ops

    expr = (x**2 * y - 3 * x / (1 + y**2) + sp.Abs(x) * sp.sign(y)) ** 2 + sp.exp(-x * y) * 0.5
    vx, vy = rng.uniform(-2, 2, 50), rng.uniform(-2, 2, 50)
    want = sp.lambdify((x, y), expr, "numpy")(vx, vy)
    got = eval(ReferencePrinter().doprint(expr), {"np": np, "x": vx, "y": vy})
    np.testing.assert_allclose(got, want, rtol=1e-14)
    # The kernel's text, compiled for one lane, gives the same numbers.
    from numba import njit

    namespace = {"fma": _ops.fma, "exp": _ops.exp, "sign": _ops.sign, "math": __import__("math")}
    exec(f"def lane(x, y):\n    return {KernelPrinter().doprint(expr)}", namespace)
    lane = njit(namespace["lane"])
    np.testing.assert_allclose([lane(a, b) for a, b in zip(vx, vy, strict=True)], want, rtol=1e-13)


def test_straight_line_shares_subexpressions():
    program = straight_line({"a": sp.sin(x) * y + sp.sin(x) ** 2, "b": sp.sin(x) * y * k}, "t")
    env = {"x": 0.3, "y": -1.2, "k": 2.0, "sin": np.sin}
    for line in program.lines(ReferencePrinter()):
        exec(line, env)
    assert env["a"] == pytest.approx(np.sin(0.3) * -1.2 + np.sin(0.3) ** 2)
    assert env["b"] == pytest.approx(np.sin(0.3) * -1.2 * 2.0)
    assert len(program.assignments) >= 1


def test_hoist_pulls_out_invariant_subexpressions():
    exprs = [sp.exp(-g * x) * k / 2, sp.Abs(x) / k, g * k * x + y]
    new, found = hoist(exprs, {g, k}, prefix="h")
    assert all(not (e.free_symbols & {g, k}) for e in new)
    values = {x: 0.7, y: -0.2, g: 1.3, k: 4.0}
    subs = {s: e.subs(values) for s, e in found.items()}
    for old, e in zip(exprs, new, strict=True):
        assert float(e.subs(subs).subs(values)) == pytest.approx(float(old.subs(values)))
    # A lone invariant symbol stays where it is: nothing is gained by a copy.
    assert hoist([k * x], {k}, "h")[1] == {}


def test_cache_finds_text_by_declaration_and_file_by_compiled_code(tmp_path, monkeypatch):
    monkeypatch.setenv("SMCTUNE_CACHE_DIR", str(tmp_path))
    built = []

    def build(text):
        def make():
            built.append(text)
            return text

        return make

    files = lambda: sorted((tmp_path / "generated").glob("smctune_gen_*.py"))  # noqa: E731
    a = cache.load_generated("probe", cache.digest(["one"]), build("VALUE = 42\n"))
    b = cache.load_generated("probe", cache.digest(["one"]), build("VALUE = 42\n"))
    assert a is b and a.VALUE == 42 and len(built) == 1  # a known declaration: nothing generated
    stamp = files()[0].stat().st_mtime_ns
    # A new declaration that generates the same text: generated again, same file, not rewritten.
    c = cache.load_generated("probe", cache.digest(["two"]), build("VALUE = 42\n"))
    assert c is a and len(built) == 2 and len(files()) == 1
    assert files()[0].stat().st_mtime_ns == stamp
    # The same text compiled with other helpers, or another text: a file of its own.
    d = cache.load_generated("probe", cache.digest(["three"]), build("VALUE = 42\n"), ["helper"])
    e = cache.load_generated("probe", cache.digest(["four"]), build("VALUE = 43\n"))
    assert d is not a and e.VALUE == 43 and len(files()) == 3


def test_texts_differing_in_docstrings_alone_share_a_file_not_a_compiled_key(tmp_path, monkeypatch):
    """Another pair's kernel of the same code (its docstring names the pair) loads the same
    module, so it is compiled once; its compiled key, which a table's provenance records of the
    text as written, stays its own."""
    monkeypatch.setenv("SMCTUNE_CACHE_DIR", str(tmp_path))
    lqr = '"""Kernel of \'lqr\'."""\nVALUE = 42  # u = -K x\n'
    sf = '"""Kernel of \'sf\'."""\nVALUE = 42\n'
    a = cache.load_generated("kernel_lqr", cache.digest(["lqr"]), lambda: lqr, ["helper"])
    b = cache.load_generated("kernel_sf", cache.digest(["sf"]), lambda: sf, ["helper"])
    assert a is b and len(list((tmp_path / "generated").glob("smctune_gen_*.py"))) == 1
    # Known declarations: read from the index, nothing generated (the builder would raise).
    keys = [cache.compiled_key(f"kernel_{n}", cache.digest([n]), lambda: 1 / 0, ["helper"])
            for n in ("lqr", "sf")]  # fmt: skip
    assert keys == [cache.digest([lqr, "helper"]), cache.digest([sf, "helper"])]
    other = cache.load_generated("kernel_x", cache.digest(["x"]), lambda: sf.replace("42", "43"))
    assert other is not a and other.VALUE == 43


def test_the_linear_families_share_each_plants_kernels():
    """lqr in either form and sf all apply u = -K x: their kernels are one text but for the
    docstring, so the cache compiles a plant's linear kernel once, not three times."""
    from smctune.controllers import make_controller
    from smctune.plants import make_plant
    from smctune.simulate.compiled._driver import kernel_for

    plant = make_plant("cartpole")
    linear = [make_controller("lqr"), make_controller("lqr", weights="cholesky"),
              make_controller("sf")]  # fmt: skip
    for mismatch in (False, True):
        kernels = {id(kernel_for(plant, c, mismatch)) for c in linear}
        assert len(kernels) == 1
    assert kernel_for(plant, make_controller("smc")) is not kernel_for(plant, linear[0])


def test_a_process_first_call_of_a_kernel_holds_its_compile_lock(tmp_path):
    """The first call (it compiles, or loads another process's code) runs under the kernel's
    lock, so that a second process blocks instead of compiling the same code; later calls
    take no lock."""
    import fcntl
    from types import SimpleNamespace

    from smctune.simulate.compiled._driver import first_call_locked

    path = tmp_path / "smctune_gen_kernel_probe.py"
    path.write_text("")
    kernel = SimpleNamespace(__file__=str(path), run=SimpleNamespace(signatures=[]))

    def held() -> bool:  # tried from another open file, as another process would
        with open(path.with_suffix(".lock"), "a") as other:
            try:
                fcntl.flock(other, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                return True
            fcntl.flock(other, fcntl.LOCK_UN)
            return False

    assert first_call_locked(kernel, held) is True
    assert not held()  # released after the call
    with pytest.raises(ZeroDivisionError):
        first_call_locked(kernel, lambda: 1 / 0)
    assert not held()  # and after a call that raised
    kernel.run.signatures.append("compiled")
    assert first_call_locked(kernel, held) is False


def test_code_of_ignores_comments_docstrings_and_layout_only():
    base = 'def f(a, b):\n    """Doc."""\n    return a + b * 2.0\n'
    same = (
        '# a comment\ndef f(a,  b):  # why\n    """Another doc,\n    longer."""\n'
        "\n    return a + (b * 2.0)\n"
    )
    assert cache.code_of(base) == cache.code_of(same)
    for changed in (base.replace("+", "-"), base.replace("2.0", "2.5"), base.replace("b *", "a *")):
        assert cache.code_of(changed) != cache.code_of(base)
    assert cache.code_of('"""Only a docstring."""\n') == cache.code_of("")


KEYS = """
from smctune.codegen.cache import digest
from smctune.controllers import make_controller
from smctune.plants import make_plant
from smctune.simulate.compiled._driver import _runs_with, kernel_key
for plant, family, mismatch in (("cartpole", "asmc", False), ("dipc", "sta", True)):
    p, c = make_plant(plant), make_controller(family)
    print(kernel_key(p, c, mismatch), digest(_runs_with()))
"""


def _keys_of_tree(tmp_path, edit) -> list[str]:
    """Kernel keys (declaration, compiled helpers) as a copy of src/ edited by ``edit`` has them."""
    import shutil

    src = tmp_path / "src"
    shutil.copytree(ROOT / "src" / "smctune", src / "smctune",
                    ignore=shutil.ignore_patterns("__pycache__"))  # fmt: skip
    edit(src / "smctune")
    env = {**os.environ, "PYTHONPATH": str(src)}
    run = subprocess.run([sys.executable, "-c", KEYS], env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    return run.stdout.split()


def _comment_everywhere(root):
    folders = ("plants", "controllers", "codegen", "simulate/compiled")
    files = [root / "objectives.py", *(f for d in folders for f in (root / d).rglob("*.py"))]
    for f in files:
        text = f.read_text()
        text = text.replace('"""', '"""Edited. ', 1)  # the first docstring of the file
        f.write_text(f"# an edited comment\n{text}\n# and another\n")


@pytest.mark.subprocess
def test_a_comment_or_docstring_anywhere_recompiles_nothing(tmp_path):
    before = _keys_of_tree(tmp_path / "a", lambda root: None)
    after = _keys_of_tree(tmp_path / "b", _comment_everywhere)
    assert len(before) == 4 and after == before  # the same declaration key finds the same file


@pytest.mark.subprocess
def test_one_arithmetic_change_in_an_inlined_helper_recompiles(tmp_path):
    def edit(root):
        f = root / "objectives.py"
        text = f.read_text()
        assert "hdt * (t0 * v0 + t1 * v1)" in text
        f.write_text(text.replace("hdt * (t0 * v0 + t1 * v1)", "hdt * (t0 * v0 - t1 * v1)"))

    before = _keys_of_tree(tmp_path / "a", lambda root: None)
    after = _keys_of_tree(tmp_path / "b", edit)
    # Both keys move for every kernel: the declaration misses, and the text, even if generated
    # the same, is compiled with other code, so it gets a file (and a compile) of its own.
    assert all(x != y for x, y in zip(before, after, strict=True))


GENERATE = """
import hashlib
from smctune.controllers import make_controller
from smctune.plants import PLANTS
from smctune.plants.generate import reference_source
from smctune.simulate.compiled.generate import kernel_source
for name in ("dipc", "furuta"):
    p = PLANTS[name]()
    print(hashlib.sha256(reference_source(p).encode()).hexdigest())
    print(hashlib.sha256(kernel_source(p, make_controller()).encode()).hexdigest())
"""


@pytest.mark.subprocess
def test_generated_code_does_not_depend_on_hash_randomisation():
    outs = []
    for seed in ("1", "12345"):
        env = os.environ | {"PYTHONHASHSEED": seed}
        run = subprocess.run(
            [sys.executable, "-c", GENERATE], capture_output=True, text=True, env=env, cwd=ROOT
        )
        assert run.returncode == 0, run.stderr
        outs.append(run.stdout)
    assert outs[0] == outs[1] and len(outs[0].split()) == 4
