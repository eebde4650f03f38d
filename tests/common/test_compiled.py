"""The compile cache (flexitraj.common.compiled): quick first libraries, the background upgrade,
parallel translation units and a key that matches the source.

Every test uses its own empty cache folder and small functions (a few ms of gcc each);
the results of each compiled library are checked against casadi's virtual machine.
"""
from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import flexitraj.common.compiled as fc

pytestmark = pytest.mark.skipif(fc._compiler() is None, reason="no C compiler")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FLEXITRAJ_CACHE", str(tmp_path))
    monkeypatch.delenv("FLEXITRAJ_NO_COMPILE", raising=False)
    monkeypatch.delenv("FLEXITRAJ_QUICK_COMPILE", raising=False)
    saved = dict(fc._LIBRARIES)
    fc._LIBRARIES.clear()
    monkeypatch.setattr(fc, "_PENDING", [])
    yield tmp_path
    fc._LIBRARIES.clear()
    fc._LIBRARIES.update(saved)


def _functions(scale=1.0):
    x = ca.SX.sym("x", 3)
    y = ca.SX.sym("y")
    f = ca.Function("tf_val", [x, y], [scale * ca.sin(x) * y, ca.sumsqr(x) + y ** 3])
    g = ca.Function("tf_hess", [x], [ca.hessian(ca.exp(x[0] * x[1]) + x[2] ** 4, x)[0]])
    return [f, g]


def _check(funcs, reference):
    rng = np.random.default_rng(3)
    for _ in range(3):
        x, y = rng.normal(size=3), float(rng.normal())
        for f in reference:
            args = [x, y][:f.n_in()]
            for got, want in zip(funcs[f.name()](*args) if f.n_out() > 1 else [funcs[f.name()](*args)],
                                 f(*args) if f.n_out() > 1 else [f(*args)]):
                np.testing.assert_allclose(np.array(got), np.array(want), rtol=1e-13, atol=1e-13)


def _libs(folder):
    return sorted(p.name for p in folder.glob("*.so"))


def test_quick_then_optimized_library(cache):
    """Large functions: a -O0 library now, the -O1 one built by the background process
    started at exit; this process keeps its quick library, the next process (here: a
    cleared in-memory cache) loads -O1."""
    funcs = _functions()
    spent = fc.compile_seconds()
    lib = fc.compile_functions(funcs, "tq", flags=fc.LARGE_FLAGS, folder="t")
    assert lib is not None
    cc = fc._compiler()
    qcc, qflags = fc.quick_builds(cc)[0]          # tcc when installed, else cc -O0
    assert fc.COMPILE_LOG[-1][1::2] == (" ".join((Path(qcc).name, *qflags)), "quick")
    assert fc.compile_seconds() - spent >= fc.COMPILE_LOG[-1][2] > 0
    _check(lib, funcs)
    srcs = fc.generate_sources(funcs, "tq")
    quick = f"tq_{fc.library_key(srcs, qcc, qflags)}.so"
    optimized = f"tq_{fc.library_key(srcs, cc, fc.LARGE_FLAGS[0])}.so"
    assert _libs(cache / "t") == [quick]
    assert fc.launch_pending() == 1
    assert fc.wait_background("t", timeout=120)
    assert sorted(_libs(cache / "t")) == sorted([quick, optimized])
    assert not list((cache / "t").glob(".bg-*"))             # the build folder is removed
    # this process keeps the build it loaded: one build of a function per process
    same = fc.compile_functions(funcs, "tq", flags=fc.LARGE_FLAGS, folder="t")
    assert same is lib
    assert fc.COMPILE_LOG[-1][1::2] == (" ".join((Path(qcc).name, *qflags)), "cached")
    fc._LIBRARIES.clear()
    again = fc.compile_functions(funcs, "tq", flags=fc.LARGE_FLAGS, folder="t")
    _check(again, funcs)
    assert fc.COMPILE_LOG[-1][1::2] == ("-O1 -fPIC -shared", "cached")
    key = fc.library_key(srcs, cc, fc.LARGE_FLAGS[0])
    assert list(fc._LIBRARIES) == [key] and fc._LIBRARIES[key] is again   # the -O1 library
    assert fc._PENDING == []                                  # nothing left to build


def test_quick_compilers(cache, monkeypatch):
    """tcc first when installed (else the C compiler at -O0); FLEXITRAJ_QUICK_CC picks one;
    the library of either computes what the virtual machine computes."""
    cc = fc._compiler()
    monkeypatch.setenv("FLEXITRAJ_QUICK_CC", Path(cc).name)
    assert fc.quick_builds(cc) == [(cc, fc.QUICK_FLAGS)]
    funcs = _functions(7.0)
    _check(fc.compile_functions(funcs, "tg", flags=fc.LARGE_FLAGS, folder="g"), funcs)
    assert fc.COMPILE_LOG[-1][1].endswith("-O0 -fPIC -shared")
    monkeypatch.delenv("FLEXITRAJ_QUICK_CC")
    import shutil
    tcc = shutil.which("tcc")
    got = fc.quick_builds(cc)
    assert got == ([(tcc, fc.TCC_FLAGS), (cc, fc.QUICK_FLAGS)] if tcc else [(cc, fc.QUICK_FLAGS)])
    if tcc:
        fc._LIBRARIES.clear()
        funcs = _functions(8.0)
        _check(fc.compile_functions(funcs, "tt", flags=fc.LARGE_FLAGS, folder="g"), funcs)
        assert fc.COMPILE_LOG[-1][1].startswith("tcc")


def test_key_follows_the_source(cache):
    """Another expression gives another library; a library is never loaded for the
    wrong source (a changed constant changes the key)."""
    a = fc.compile_functions(_functions(1.0), "tk", flags=fc.FAST_FLAGS[1:], folder="k")
    b = fc.compile_functions(_functions(2.0), "tk", flags=fc.FAST_FLAGS[1:], folder="k")
    _check(a, _functions(1.0))
    _check(b, _functions(2.0))
    assert len(_libs(cache / "k")) == 2
    srcs1, srcs2 = fc.generate_sources(_functions(1.0), "tk"), fc.generate_sources(_functions(2.0), "tk")
    assert [n for n, _ in srcs1] == ["tk_tf_val.c", "tk_tf_hess.c"]     # a unit per function
    cc = fc._compiler()
    assert fc.library_key(srcs1, cc, ("-O2",)) != fc.library_key(srcs2, cc, ("-O2",))
    assert fc.library_key(srcs1, cc, ("-O2",)) != fc.library_key(srcs1, cc, ("-O1",))


def test_quick_off_and_one_background_at_a_time(cache, monkeypatch):
    """FLEXITRAJ_QUICK_COMPILE=0: the optimized library in the foreground; a held lock
    stops a second background compile."""
    monkeypatch.setenv("FLEXITRAJ_QUICK_COMPILE", "0")
    funcs = _functions(3.0)
    lib = fc.compile_functions(funcs, "tz", flags=fc.LARGE_FLAGS, folder="z")
    _check(lib, funcs)
    cc = fc._compiler()
    srcs = fc.generate_sources(funcs, "tz")
    assert _libs(cache / "z") == [f"tz_{fc.library_key(srcs, cc, fc.LARGE_FLAGS[0])}.so"]
    assert fc._PENDING == []
    monkeypatch.setenv("FLEXITRAJ_QUICK_COMPILE", "1")
    (cache / "w").mkdir()
    (cache / "w" / fc.LOCK_FILE).write_text("another\n")
    fc.compile_functions(_functions(4.0), "tw", flags=fc.LARGE_FLAGS, folder="w")
    assert fc.launch_pending() == 0                           # the lock is held
    assert len(_libs(cache / "w")) == 1                       # the quick one only


def test_corrupt_library_is_rebuilt_not_loaded(cache):
    """A damaged file under the right key is never used: it is compiled again."""
    funcs = _functions(5.0)
    flags = fc.FAST_FLAGS[1:]
    key = fc.library_key(fc.generate_sources(funcs, "tc"), fc._compiler(), flags[0])
    (cache / "c").mkdir()
    lib = cache / "c" / f"tc_{key}.so"
    lib.write_bytes(b"not a library")
    got = fc.compile_functions(funcs, "tc", flags=flags, folder="c")
    _check(got, funcs)
    assert lib.stat().st_size > 1000 and lib.read_bytes()[:4] == b"\x7fELF"


def test_parallel_units_report_compiler_errors(cache):
    bad = [("bad_a.c", "int f(void) { return 0; }\n"), ("bad_b.c", "this is not C\n")]
    with pytest.raises(Exception) as info:
        fc.build_library(bad, cache / "bad.so", cc=fc._compiler(), flags=("-O0", "-fPIC", "-shared"))
    assert "bad_b.c" in str(info.value) or "error" in fc._reason(info.value)
    assert not (cache / "bad.so").exists()
