"""LLVM intrinsics the kernels call by name, and four-lane vectors of float64.

The arithmetic functions (:func:`fma`, :func:`mul`, :func:`add`, :func:`sub`, :func:`neg`) take
float64 scalars or :data:`Lanes`, four float64 values that numba holds as one LLVM vector
(``<4 x double>``: one AVX2 register); a scalar beside lanes is broadcast to every lane. Each lane
is rounded as the scalar operation rounds it, so one source written with these functions computes
the same bits scalar or four lanes wide (``kernels.modal``: one mode, four modes of one copy side by
side, or four copies in lockstep).
Why not leave it to LLVM: numba runs LLVM's loop vectoriser, which needs run-time alias checks
between arrays numba cannot declare disjoint, and leaves LLVM's SLP vectoriser off
(``NUMBA_SLP_VECTORIZE``), so four copies written out side by side stay scalar. Why a vector type
of its own rather than a tuple of four floats: a tuple that crosses a loop's back edge (a running
sum) is split into four scalars there, and rebuilt into a vector at every use: 30 shuffle
instructions a mode in the lockstep pass's loop, none with this type (docs/performance.md).

:func:`splat` makes lanes of one scalar and :func:`pack` of four; :func:`load_lanes` and
:func:`store_lanes` move ``a[row, column:column + 4]`` of a C-contiguous float64 matrix (the copy
axis last) to and from lanes, :func:`load_run` and :func:`store_run` ``a[index:index + 4]`` of a
C-contiguous float64 vector, unchecked: the caller keeps the four entries inside the array.
:func:`lane` reads one lane, :func:`spread` broadcasts one lane to all four, and :func:`transpose`
turns four lanes (rows) into their four columns, in registers.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic, models, register_model

LANES = 4
_DOUBLE = ir.DoubleType()
_VECTOR = ir.VectorType(_DOUBLE, LANES)
_I32 = ir.IntType(32)


class LanesType(types.Type):
    """numba's type of :data:`Lanes`: made in compiled code only (no boxing to Python)."""

    def __init__(self) -> None:
        super().__init__(name=f"Lanes({LANES} x float64)")


Lanes = LanesType()


@register_model(LanesType)
class _LanesModel(models.PrimitiveModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, _VECTOR)


def _vector(builder, value, typ):
    """The LLVM <4 x double> of a Lanes value (itself), or of a scalar broadcast."""
    if typ == Lanes:
        return value
    vector = builder.insert_element(ir.Constant(_VECTOR, ir.Undefined), value, ir.Constant(_I32, 0))
    return builder.shuffle_vector(vector, vector, ir.Constant(ir.VectorType(_I32, LANES), [0] * LANES))


def _arithmetic(args, scalar_build, vector_build=None):
    """The signature and code generator of an elementwise operation on float64 or Lanes operands;
    None (no match) for other types. ``vector_build`` defaults to ``scalar_build`` (LLVM's fmul,
    fadd, fsub and fneg take vectors as they take scalars)."""
    if not all(a == types.float64 or a == Lanes for a in args):
        return None
    if all(a == types.float64 for a in args):

        def scalar_codegen(context, builder, sig, values):
            return scalar_build(builder, *values)

        return types.float64(*args), scalar_codegen

    build = scalar_build if vector_build is None else vector_build

    def vector_codegen(context, builder, sig, values):
        return build(builder, *(_vector(builder, v, t) for v, t in zip(values, sig.args)))

    return Lanes(*args), vector_codegen


def _call_fma(builder, operand_type, name, operands):
    function = cgutils.get_or_insert_function(builder.module, ir.FunctionType(operand_type, [operand_type] * 3), name)
    return builder.call(function, operands)


@intrinsic
def fma(typingctx, a, b, c):
    """a * b + c rounded once (LLVM's ``llvm.fma``), in every compiled form alike: scalar or
    vectorised, inlined or not. (fastmath's 'contract' lets LLVM choose which products to fuse, and
    its choice depends on the code around.) Without FMA hardware it is a libm call: slow, the same
    result."""
    return _arithmetic(
        (a, b, c),
        lambda builder, *v: _call_fma(builder, _DOUBLE, "llvm.fma.f64", v),
        lambda builder, *v: _call_fma(builder, _VECTOR, "llvm.fma.v4f64", v),
    )


@intrinsic
def mul(typingctx, a, b):
    """a * b (scalars or lanes)."""
    return _arithmetic((a, b), lambda builder, x, y: builder.fmul(x, y))


@intrinsic
def add(typingctx, a, b):
    """a + b (scalars or lanes)."""
    return _arithmetic((a, b), lambda builder, x, y: builder.fadd(x, y))


@intrinsic
def sub(typingctx, a, b):
    """a - b (scalars or lanes)."""
    return _arithmetic((a, b), lambda builder, x, y: builder.fsub(x, y))


@intrinsic
def neg(typingctx, a):
    """-a (scalars or lanes): the sign flipped, exact."""
    return _arithmetic((a,), lambda builder, x: builder.fneg(x))


@intrinsic
def splat(typingctx, x):
    """Lanes holding ``x`` in every lane."""
    if x != types.float64:
        return None

    def codegen(context, builder, sig, args):
        return _vector(builder, args[0], types.float64)

    return Lanes(x), codegen


def _is_lane_matrix(array, row, column) -> bool:
    return (
        isinstance(array, types.Array) and array.ndim == 2 and array.dtype == types.float64 and array.layout == "C"
        and isinstance(row, types.Integer) and isinstance(column, types.Integer)
    )  # fmt: skip


def _lane_pointer(context, builder, array_type, array, indices):
    """A <4 x double> pointer at ``array[indices]`` (four adjacent entries from there)."""
    values = context.make_array(array_type)(context, builder, array)
    pointer = cgutils.get_item_pointer(context, builder, array_type, values, indices)
    return builder.bitcast(pointer, _VECTOR.as_pointer())


@intrinsic
def load_lanes(typingctx, array, row, column):
    """``array[row, column:column + 4]`` as lanes (one vector load; no bounds check)."""
    if not _is_lane_matrix(array, row, column):
        return None

    def codegen(context, builder, sig, args):
        pointer = _lane_pointer(context, builder, sig.args[0], args[0], [args[1], args[2]])
        return builder.load(pointer, align=8)

    return Lanes(array, row, column), codegen


@intrinsic
def store_lanes(typingctx, array, row, column, values):
    """``array[row, column:column + 4] = values`` (one vector store; no bounds check)."""
    if not (_is_lane_matrix(array, row, column) and values == Lanes):
        return None

    def codegen(context, builder, sig, args):
        pointer = _lane_pointer(context, builder, sig.args[0], args[0], [args[1], args[2]])
        builder.store(args[3], pointer, align=8)
        return context.get_dummy_value()

    return types.none(array, row, column, values), codegen


def _is_lane_vector(array, index) -> bool:
    return (
        isinstance(array, types.Array) and array.ndim == 1 and array.dtype == types.float64 and array.layout == "C"
        and isinstance(index, types.Integer)
    )  # fmt: skip


@intrinsic
def load_run(typingctx, array, index):
    """``array[index:index + 4]`` of a C-contiguous float64 vector as lanes (one vector load; no
    bounds check)."""
    if not _is_lane_vector(array, index):
        return None

    def codegen(context, builder, sig, args):
        return builder.load(_lane_pointer(context, builder, sig.args[0], args[0], [args[1]]), align=8)

    return Lanes(array, index), codegen


@intrinsic
def store_run(typingctx, array, index, values):
    """``array[index:index + 4] = values`` (one vector store; no bounds check)."""
    if not (_is_lane_vector(array, index) and values == Lanes):
        return None

    def codegen(context, builder, sig, args):
        builder.store(args[2], _lane_pointer(context, builder, sig.args[0], args[0], [args[1]]), align=8)
        return context.get_dummy_value()

    return types.none(array, index, values), codegen


def _lane_literal(k) -> bool:
    return isinstance(k, types.IntegerLiteral) and 0 <= k.literal_value < LANES


@intrinsic
def lane(typingctx, values, k):
    """Lane ``k`` (a literal 0-3) of ``values``, a float64."""
    if not (values == Lanes and _lane_literal(k)):
        return None
    index = k.literal_value

    def codegen(context, builder, sig, args):
        return builder.extract_element(args[0], ir.Constant(_I32, index))

    return types.float64(values, k), codegen


@intrinsic
def spread(typingctx, values, k):
    """Lanes holding lane ``k`` (a literal 0-3) of ``values`` in every lane."""
    if not (values == Lanes and _lane_literal(k)):
        return None
    index = k.literal_value

    def codegen(context, builder, sig, args):
        return builder.shuffle_vector(args[0], args[0], ir.Constant(ir.VectorType(_I32, LANES), [index] * LANES))

    return Lanes(values, k), codegen


@intrinsic
def pack(typingctx, a, b, c, d):
    """Lanes (a, b, c, d) of four float64."""
    if not all(x == types.float64 for x in (a, b, c, d)):
        return None

    def codegen(context, builder, sig, args):
        vector = ir.Constant(_VECTOR, ir.Undefined)
        for k, value in enumerate(args):
            vector = builder.insert_element(vector, value, ir.Constant(_I32, k))
        return vector

    return Lanes(a, b, c, d), codegen


@intrinsic
def transpose(typingctx, a, b, c, d):
    """The 4 x 4 transpose of the rows a, b, c, d: four lanes, the k-th holding lane k of each row
    (eight shuffles, no memory)."""
    if not all(x == Lanes for x in (a, b, c, d)):
        return None

    def codegen(context, builder, sig, args):
        def shuffle(x, y, mask):
            return builder.shuffle_vector(x, y, ir.Constant(ir.VectorType(_I32, LANES), mask))

        a, b, c, d = args
        ab_even, ab_odd = shuffle(a, b, [0, 4, 2, 6]), shuffle(a, b, [1, 5, 3, 7])
        cd_even, cd_odd = shuffle(c, d, [0, 4, 2, 6]), shuffle(c, d, [1, 5, 3, 7])
        columns = (
            shuffle(ab_even, cd_even, [0, 1, 4, 5]), shuffle(ab_odd, cd_odd, [0, 1, 4, 5]),
            shuffle(ab_even, cd_even, [2, 3, 6, 7]), shuffle(ab_odd, cd_odd, [2, 3, 6, 7]),
        )  # fmt: skip
        return context.make_tuple(builder, sig.return_type, columns)

    return types.UniTuple(Lanes, LANES)(a, b, c, d), codegen
