"""LLVM intrinsics the kernels call by name."""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


@intrinsic
def fma(typingctx, a, b, c):
    """a * b + c rounded once (LLVM's ``llvm.fma``), in every compiled form alike: scalar or
    vectorised, inlined or not. (fastmath's 'contract' lets LLVM choose which products to fuse, and
    its choice depends on the code around.) Without FMA hardware it is a libm call: slow, the same
    result."""
    signature = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, sig, args):
        double = ir.DoubleType()
        llvm_fma = cgutils.get_or_insert_function(builder.module, ir.FunctionType(double, [double] * 3), "llvm.fma.f64")
        return builder.call(llvm_fma, args)

    return signature, codegen
