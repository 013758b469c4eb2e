"""The compiler settings of the compiled steps (models/jit), as their docstrings state them:
cached, without the GIL, the fast-math flags that keep NaN and infinity, inlined where asked, and
a rule that stays a plain function for Python callers while compiled callers inline it.
"""
from __future__ import annotations

import numpy as np
import pytest

from trainbridge.models import jit as jit_module

numba = pytest.importorskip("numba")  # a dependency; the compiled steps need it


def add_one(x):
    return x + 1.0


def test_compiled_functions_are_cached_free_of_the_gil_and_keep_non_finite_numbers():
    assert jit_module.FASTMATH == {"reassoc", "contract", "nsz", "arcp"}  # no "nnan", "ninf"
    for wrap, inline in ((jit_module.jit, None), (jit_module.jit_inlined, "always")):
        f = wrap(add_one)
        opts = f.targetoptions
        assert opts["nogil"] is True and opts["fastmath"] == jit_module.FASTMATH and opts.get("inline") == inline
        assert type(f._cache).__name__ == "FunctionCache"  # cache=True: on disk, not numba's null cache
        assert f(1.0) == 2.0 and np.isnan(f(np.nan))


def test_a_rule_is_the_function_itself_and_compiled_callers_inline_it():
    def twice_minus_one(x):
        return 2.0 * x - 1.0

    rule = jit_module.rule(twice_minus_one)
    assert rule is twice_minus_one
    np.testing.assert_array_equal(rule(np.array([1.0, 2.0])), [1.0, 3.0])  # numpy callers: elementwise

    def caller(x):
        return rule(x) + 1.0

    # compiled afresh (numba's cache would load a caller compiled before without typing the rule)
    compiled = numba.njit(cache=False)(caller)
    assert compiled(3.0) == 6.0
    # inlined into the caller at numba's IR level: the caller's IR holds the rule's arithmetic,
    # not a call
    ir = next(iter(compiled.inspect_llvm().values()))
    assert "twice_minus_one" not in ir


def test_the_cache_root_follows_numba_then_xdg_then_home(monkeypatch, tmp_path):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert jit_module.cache_root() == tmp_path / "numba" / "trainbridge"
    monkeypatch.setenv("NUMBA_CACHE_DIR", "")  # set but empty: not a folder
    assert jit_module.cache_root() == tmp_path / "xdg" / "trainbridge" / "numba"
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    assert jit_module.cache_root() == tmp_path / "xdg" / "trainbridge" / "numba"
    monkeypatch.setenv("XDG_CACHE_HOME", "")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert jit_module.cache_root() == tmp_path / "home" / ".cache" / "trainbridge" / "numba"


def _ours(impl) -> list:
    return [c for c in impl._locator_classes if getattr(c, "root", None) == jit_module.PACKAGE_ROOT]


def test_the_package_locator_keys_the_cache_by_content_and_folder(monkeypatch, tmp_path):
    """Registered once, first; a function of the package is cached under
    cache_root / <package>-<digest> / <its folder>, one outside it is left to numba."""
    from numba.core import caching

    from trainbridge.models.solvers import partitioned_kernels

    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl")
    assert len(_ours(impl)) == 1  # at import (other copies of the package, an FMU's, add their own)
    saved = list(impl._locator_classes)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    try:
        impl._locator_classes.remove(_ours(impl)[0])
        jit_module._register_cache_locator()
        jit_module._register_cache_locator()  # a second time: still one
        assert len(_ours(impl)) == 1 and impl._locator_classes[0] is _ours(impl)[0]
        assert impl._locator_classes[1:] == [c for c in saved if getattr(c, "root", None) != jit_module.PACKAGE_ROOT]
        locator = _ours(impl)[0]
        py = partitioned_kernels.history.py_func
        found = locator.from_function(py, py.__code__.co_filename)
        expected = tmp_path / "trainbridge" / f"{jit_module.PACKAGE_NAME}-{jit_module.package_digest()}" / "solvers"
        assert found.get_cache_path() == str(expected) and expected.is_dir()
        assert found.get_disambiguator() == str(py.__code__.co_firstlineno)
        assert found.get_source_stamp() == locator(py, py.__code__.co_filename).get_source_stamp()
        assert locator.from_function(add_one, __file__) is None  # not of the package
    finally:
        impl._locator_classes[:] = saved


def test_a_bound_function_calls_the_compiled_entry_of_its_key():
    f = numba.njit(cache=False)(add_one)
    bound = jit_module.Bound(f)
    assert bound.fn is f and bound("k", 1.0) == 2.0
    entry = bound._entries["k"]
    assert entry is f.overloads[(numba.float64,)].entry_point and entry(2.5) == 3.5
    bound._entries["k"] = lambda x: -x  # later calls of the key go straight to its entry
    assert bound("k", 1.0) == -1.0 and bound("other", 1.0) == 2.0
    assert set(bound._entries) == {"k", "other"}
    plain = jit_module.Bound(add_one)  # no numba dispatcher: called as it is, nothing kept
    assert plain("k", 1.0) == 2.0 and plain._entries == {}


class _Dispatcher:
    """A stand-in for a numba dispatcher: ``overloads`` by argument types, ``typeof_pyval``."""

    def __init__(self, overloads, typeof=type):
        self.overloads, self._typeof = overloads, typeof

    def __call__(self, x):
        return x + 1.0

    def typeof_pyval(self, a):
        return self._typeof(a)


class _Compiled:
    def __init__(self, entry_point):
        self.entry_point = entry_point


def _raise(a):
    raise TypeError("no numba type")


def test_a_bound_function_keeps_dispatching_where_no_machine_code_is_found():
    unknown = jit_module.Bound(_Dispatcher({}))  # no entry of these types
    assert unknown("k", 1.0) == 2.0 and unknown("k", 1.0) == 2.0 and unknown._entries == {}
    untyped = jit_module.Bound(_Dispatcher({(float,): _Compiled(abs)}, typeof=_raise))
    assert untyped("k", 1.0) == 2.0 and untyped("k", 1.0) == 2.0 and untyped._entries == {}
    no_entry = jit_module.Bound(_Dispatcher({(float,): object()}))  # a compiled result without one
    assert no_entry("k", 1.0) == 2.0 and no_entry._entries == {}
    found = jit_module.Bound(_Dispatcher({(float,): _Compiled(abs)}))
    assert found("k", -1.0) == 0.0 and found._entries == {"k": abs} and found("k", -1.0) == 1.0


def _reregistered(monkeypatch, caching, impl, **layout):
    """Register the package locator again with numba's ``caching`` laid out as ``layout``
    (None: the attribute missing); return the locator classes it leaves."""
    saved = list(impl._locator_classes)
    impl._locator_classes[:] = [c for c in saved if getattr(c, "root", None) != jit_module.PACKAGE_ROOT]
    try:
        with monkeypatch.context() as m:
            for name, value in layout.items():
                if value is None:
                    m.delattr(caching, name, raising=False)
                else:
                    m.setattr(caching, name, value, raising=False)
            jit_module._register_cache_locator()
        return list(impl._locator_classes)
    finally:
        impl._locator_classes[:] = saved


def test_the_locator_is_registered_in_either_numba_layout_and_skipped_in_another(monkeypatch, caplog):
    import logging

    from numba.core import caching

    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl")
    others = [c for c in impl._locator_classes if getattr(c, "root", None) != jit_module.PACKAGE_ROOT]
    # the cache implementation under its older, private name
    after = _reregistered(monkeypatch, caching, impl, CacheImpl=None, _CacheImpl=impl)
    assert getattr(after[0], "root", None) == jit_module.PACKAGE_ROOT and after[1:] == others
    with caplog.at_level(logging.DEBUG, logger="trainbridge.models.jit"):
        for missing in ("_CacheLocator", "_SourceFileBackedLocatorMixin"):
            caplog.clear()
            assert _reregistered(monkeypatch, caching, impl, **{missing: None}) == others
            assert [r.getMessage() for r in caplog.records] == [
                "numba has no cache locator hook here: compiled functions cached beside the sources"]
        caplog.clear()
        after = _reregistered(monkeypatch, caching, impl, CacheImpl=None, _CacheImpl=None)
        assert after == others and len(caplog.records) == 1
