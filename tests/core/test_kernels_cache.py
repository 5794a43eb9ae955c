"""numba's disk cache cannot go stale: editing a module a kernel inlines forces a compile.

numba keys a cached kernel by its own file and bytecode only.  The kernels of
``offshore_gym.integrators`` (their own factories) and every other kernel that reaches
another module's code (:func:`offshore_gym.parallel.keyed_njit`) carry
:func:`offshore_gym.parallel.source_key` of every source they inline as a closure constant,
which numba's cache key includes.  These tests check the mechanism on a small package in a
temporary folder (a dependency module inlined into a kernel module), in fresh interpreters:
a plain ``njit(cache=True)`` kernel runs the stale code after the dependency is edited, the
keyed kernels recompile; and they check that every kernel of the project that reaches
another module's code is keyed, on the sources it inlines.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import os
import pkgutil
import shutil
import subprocess
import sys
import textwrap
import types
from pathlib import Path

import pytest
from numba.core.registry import CPUDispatcher

from analysis.lsl import _kernels as lsl_kernels
from analysis.rare import kernels as rare_kernels
from analysis.risk import closed_loop_kernels
from offshore_gym import integrators, libm_sincos, models, rng
from offshore_gym.attractors import _variational
from offshore_gym.parallel import keyed_njit, source_key

DEP = """
from numba import njit

@njit(cache=True, inline="always")
def value():
    return {value}
"""

KERN = """
from pathlib import Path
from numba import njit
from offshore_gym.parallel import keyed_njit, source_key
from . import dep

def plain_py(n):
    return dep.value() * n

plain = njit(cache=True)(plain_py)

def _make():
    KEY = source_key(dep.__file__, __file__)

    def keyed(n):
        _tag = KEY
        return dep.value() * n

    return njit(cache=True)(keyed)

keyed = _make()

@keyed_njit((dep.__file__, __file__), cache=True)
def helped(key):
    def helped(n):
        _tag = key
        return dep.value() * n
    return helped
"""


def _run(tmp: Path) -> tuple[float, float, float]:
    code = "from pkg import kern; print(kern.plain(1), kern.keyed(1), kern.helped(1))"
    env = {**os.environ, "PYTHONPATH": f"{tmp}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    env.pop("NUMBA_CACHE_DIR", None)
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp, env=env, check=True,
                         capture_output=True, text=True).stdout.split()
    return float(out[0]), float(out[1]), float(out[2])


def test_source_key_changes_with_any_source(tmp_path) -> None:
    a, b = tmp_path / "a.py", tmp_path / "b.py"
    a.write_text("x = 1\n")
    b.write_text("y = 2\n")
    k0 = source_key(a, b)
    assert source_key(a, b) == k0 and 0 <= k0 < 2**60
    b.write_text("y = 3\n")
    assert source_key(a, b) != k0
    assert source_key(b, a) != source_key(a, b)  # the order is part of the key
    # the integrators' key covers the modules they inline and the sincos table compiled in
    assert integrators._SOURCE_KEY == source_key(rng.__file__, models.__file__,
                                                 libm_sincos.__file__, libm_sincos.TABLE_PATH,
                                                 integrators.__file__)


def test_editing_an_inlined_module_recompiles_the_keyed_kernel(tmp_path) -> None:
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "kern.py").write_text(textwrap.dedent(KERN))
    (pkg / "dep.py").write_text(DEP.format(value="1.0"))
    assert _run(tmp_path) == (1.0, 1.0, 1.0)
    assert _run(tmp_path) == (1.0, 1.0, 1.0)  # from the cache
    assert len(list((pkg / "__pycache__").glob("kern.*.nbi"))) == 3
    (pkg / "dep.py").write_text(DEP.format(value="2.0"))
    plain, keyed, helped = _run(tmp_path)
    assert plain == 1.0, "numba's own cache key did not go stale: this test checks nothing"
    assert keyed == 2.0
    assert helped == 2.0


def test_the_package_kernels_load_from_the_cache() -> None:
    """Serial and parallel builds are cacheable (no dynamic globals) and keyed apart."""
    code = textwrap.dedent("""
        import numpy as np
        from offshore_gym import BargeParams, Simulator, WaveForcing
        from offshore_gym.integrators import kernel
        sim = Simulator(BargeParams(), WaveForcing(sigma=0.01), scheme="heun")
        out = []
        for par in (False, True):
            sim.run([1.0, 0.0], n_paths=8, n_steps=2, seed=1)  # any call: compiles or loads
            fn = kernel(0, sim.scheme.code, 1, par)
            z = sim.initial_state(np.array([1.0, 0.0]), 300)
            fn(z, 0.0, 0, 3, sim.dt, sim._p, sim._w, np.arange(300, dtype=np.uint64),
               np.zeros((1, 2)), sim._jfreq, sim._jamp, np.zeros((1, 1)), np.zeros((0, 2)),
               np.zeros(300, dtype=np.int64))
            out.append(sum(fn.stats.cache_hits.values()))
        print(*out)
    """)
    runs = [subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                           text=True) for _ in range(2)]
    assert "Cannot cache" not in runs[0].stderr + runs[1].stderr
    assert runs[1].stdout.split() == ["1", "1"]


def _cell_values(dispatcher: CPUDispatcher) -> list[object]:
    return [c.cell_contents for c in dispatcher.py_func.__closure__ or ()]


KEYED = {  # module -> (the modules its kernels inline, its keyed kernels)
    _variational: ((models, integrators), ("_rates", "flow_variational")),
    rare_kernels: ((rng, models, integrators), ("draw_normals", "_tables", "advance_given")),
    lsl_kernels: ((models,), ("_rates", "propagate_single")),
    closed_loop_kernels: ((models, lsl_kernels), ("_stage", "_advance_row", "_run_row",
                                                "closed_loop_run",
                                                "closed_loop_run_parallel")),
}


@pytest.mark.parametrize("module", list(KEYED), ids=lambda m: m.__name__)
def test_the_kernels_hold_the_key_of_what_they_inline(module, tmp_path) -> None:
    deps, names = KEYED[module]
    sources = [Path(m.__file__) for m in (*deps, module)]
    for name in names:
        assert source_key(*sources) in _cell_values(getattr(module, name)), name
    # the key of an edited copy of the first inlined module differs: numba's index key,
    # which hashes the closure cells, changes with it and the kernel is compiled afresh
    copies = [tmp_path / f"{i}_{p.name}" for i, p in enumerate(sources)]
    for src, dst in zip(sources, copies, strict=True):
        shutil.copyfile(src, dst)
    assert source_key(*copies) == source_key(*sources)
    with copies[0].open("a") as f:
        f.write("\n# edited\n")
    assert source_key(*copies) != source_key(*sources)


def test_keyed_njit_rejects_a_kernel_without_its_key(tmp_path) -> None:
    src = tmp_path / "a.py"
    src.write_text("x = 1\n")

    def forgets(key):
        def kernel(n):
            return 2 * n
        return kernel

    with pytest.raises(TypeError, match="must read its argument"):
        keyed_njit((src,), cache=True)(forgets)
    with pytest.raises(TypeError, match="sequence of paths"):
        keyed_njit(src, cache=True)

    @keyed_njit((src,))
    def doubles(key):
        def doubles(n):
            _tag = key  # noqa: F841
            return 2 * n
        return doubles

    assert doubles(3) == 6 and source_key(src) in _cell_values(doubles)


# Kernels known to reach another module's code without a key yet, each with its owner's
# reason; an entry here is a defect to fix, not a permission.
NOT_YET_KEYED: set[str] = set()


def _project_imports(path: Path) -> set[str]:
    """Names a module imports from the project's packages (`from offshore_gym... import x`)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module and \
                node.module.split(".")[0] in ("offshore_gym", "analysis", "agents"):
            names |= {a.asname or a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level > 0:
            names |= {a.asname or a.name for a in node.names}
    return names


def _names(code: types.CodeType) -> set[str]:
    out = set(code.co_names)
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            out |= _names(c)
    return out


def test_every_kernel_that_reaches_another_module_is_keyed() -> None:
    """A kernel (not ``inline="always"``) that reads a name imported from another project
    module -- a kernel or a constant -- or calls such a kernel of its own module holds the
    key of its module's ``_SOURCES`` (numba's key of its own file covers nothing else)."""
    modules = []
    for pkg in ("offshore_gym", "analysis", "agents"):
        root = importlib.import_module(pkg)
        for info in pkgutil.walk_packages(root.__path__, pkg + "."):
            if info.name.endswith("__main__"):
                continue
            source = importlib.util.find_spec(info.name).origin
            if source and "njit" in Path(source).read_text():
                modules.append(importlib.import_module(info.name))
    assert _variational in modules and lsl_kernels in modules
    unkeyed, checked = [], 0
    for module in modules:
        imported = _project_imports(Path(module.__file__))
        kernels = {n: d for n, d in vars(module).items() if isinstance(d, CPUDispatcher)
                   and d.py_func.__module__ == module.__name__}
        reach = {n: _names(d.py_func.__code__) for n, d in kernels.items()}
        outside = {n for n, used in reach.items() if used & imported}
        while True:  # a kernel calling (and so linking) one that reaches outside
            more = {n for n, used in reach.items() if used & outside} - outside
            if not more:
                break
            outside |= more
        for name in outside:
            d = kernels[name]
            if d.targetoptions.get("inline") == "always":
                continue  # compiled into its callers, which are checked
            checked += 1
            sources = getattr(module, "_SOURCES", None)
            if sources is None or source_key(*sources) not in _cell_values(d):
                unkeyed.append(f"{module.__name__}.{name}")
    assert checked >= 9
    assert sorted(unkeyed) == sorted(NOT_YET_KEYED)
