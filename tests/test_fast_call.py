"""BoundFunction / evaluate: the same numbers as a plain CasADi call, without the conversion."""

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rotoropt._util.fast_call import BoundFunction, BufferedFunction, evaluate


def _affine():
    x = ca.SX.sym("x", 3)
    c = ca.SX.sym("c", 2)
    return ca.Function(
        "affine", [x, c], [x * c[0] + c[1], ca.sum1(x) * c.T], ["x", "c"], ["y", "s"]
    )


@settings(max_examples=25, deadline=None)
@given(
    columns=st.integers(1, 4),
    repeat=st.integers(1, 3),
    seed=st.integers(0, 2**32 - 1),
)
def test_equals_a_plain_call_with_repeated_inputs(columns, repeat, seed):
    # A mapaccum'd Function takes (rows, N) inputs; CasADi repeats a narrower argument.
    # The bound route must read the same column-major numbers and repeat them the same
    # way: exact equality, since both run the same compiled instructions on the same data.
    f = _affine().map(columns * repeat)
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(3, columns * repeat))
    c = rng.normal(size=(2, columns))
    expected = [np.asarray(v) for v in f(x, c)]
    for got in (evaluate(f, x, c), BoundFunction(f)(x, c)):
        for g, e in zip(got, expected, strict=True):
            assert g.shape == e.shape
            np.testing.assert_array_equal(g, e)


def test_vectors_and_reuse():
    f = _affine()
    bound = BoundFunction(f)
    first = [r.copy() for r in bound(np.array([1.0, 2.0, 3.0]), [2.0, 1.0])]
    np.testing.assert_array_equal(first[0].ravel(), [3.0, 5.0, 7.0])
    np.testing.assert_array_equal(first[1], [[12.0, 6.0]])
    second = bound(np.zeros(3), [1.0, -1.0])
    np.testing.assert_array_equal(second[0].ravel(), [-1.0, -1.0, -1.0])
    np.testing.assert_array_equal(first[0].ravel(), [3.0, 5.0, 7.0])  # the copy is kept


def test_flat_buffers_take_values_or_assigned_args():
    # The MPCs' per-step route: flat nonzeros in, flat nonzeros out, the same numbers as
    # a plain call (exactly: the same instructions on the same data).
    f = _affine()
    buffered = BufferedFunction(f)
    y, s = buffered([1.0, 2.0, 3.0], [2.0, 1.0])
    np.testing.assert_array_equal(y, np.asarray(f([1.0, 2.0, 3.0], [2.0, 1.0])[0]).ravel())
    np.testing.assert_array_equal(s, [12.0, 6.0])
    buffered.args[1][:] = [1.0, -1.0]  # assigned in place, then called with one value
    y, _ = buffered(np.zeros(3))
    np.testing.assert_array_equal(y, [-1.0, -1.0, -1.0])


def test_shape_errors_name_the_input():
    f = _affine().map(4)
    with pytest.raises(ValueError, match=r"input c is 2 x 4; got shape \(2, 3\)"):
        evaluate(f, np.zeros((3, 4)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"input x is 3 x 4; got shape \(2, 4\)"):
        evaluate(f, np.zeros((2, 4)), np.zeros((2, 4)))
    with pytest.raises(ValueError, match="takes 2 inputs"):
        evaluate(f, np.zeros((3, 4)))


def test_sparse_inputs_are_refused():
    x = ca.SX.sym("x", ca.Sparsity.diag(2))
    f = ca.Function("diag", [x], [ca.sum1(ca.sum2(x))], ["d"], ["s"])
    with pytest.raises(ValueError, match="input d is not dense"):
        BoundFunction(f)
