"""numba kernels: pure functions on arrays."""
