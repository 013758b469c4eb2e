"""The compiler settings of the compiled steps (models/jit), as their docstrings state them:
cached, without the GIL, the fast-math flags that keep NaN and infinity, inlined where asked, and
a rule that stays a plain function for Python callers while compiled callers inline it.
"""
from __future__ import annotations

import numpy as np
import pytest

from trainbridge.models import jit as jit_module

pytestmark = pytest.mark.skipif(not jit_module.available(), reason="numba is not installed here")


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

    assert jit_module.jit(caller)(3.0) == 6.0
