"""numba kernels: pure functions on arrays.

numba's on-disk cache checks only the source file of the function it caches, not the files of the
kernels that function calls (and compiles into itself): after an edit of ``banded.py``, the cached
``advance_modal`` would go on running the old solve. So the cache of this package is dropped
whenever any kernel source changes (a digest of them all is kept beside it).
"""

from __future__ import annotations

import hashlib
from pathlib import Path


def _drop_stale_numba_cache() -> None:
    here = Path(__file__).parent
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in sorted(here.glob("*.py")))).hexdigest()
    cache = here / "__pycache__"
    stamp = cache / "numba-kernels-source.sha256"
    try:
        if stamp.read_text() == digest:
            return
    except OSError:
        pass
    try:
        cache.mkdir(exist_ok=True)
        for stale in cache.glob("*.nb[ic]"):
            stale.unlink(missing_ok=True)
        stamp.write_text(digest)
    except OSError:  # a read-only installation: numba then keeps no cache here either
        pass


_drop_stale_numba_cache()
