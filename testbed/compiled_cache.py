"""Where numba keeps its compiled code: one folder per content of the project's kernels.

Why: numba's on-disk cache checks only the source file of the function it caches, not
those of the functions it calls, which it compiles into it. A kernel edited in one module
(testbed/energy_read.py) left the cached code of its callers in another
(testbed/safety.py) running the old kernel: a 200-run campaign flew the old plan, row for
row, while the edited module's own functions had the new one. So, unless NUMBA_CACHE_DIR
is set, the cache is a folder named by a hash of every kernel source of the project (the
.py files of reach and testbed that import numba), under $GLIDEBACK_CACHE (default
~/.cache/glideback, beside the envelopes)/numba: an edited kernel compiles everything
afresh once (a few minutes), an edit elsewhere changes nothing. The folders of earlier
kernels stay until deleted.

Pure standard library, run from testbed/__init__.py: no numba import here, so that a
campaign worker can still set its thread count before numba starts (campaign._init_worker).
"""

import hashlib
import os
import sys
from pathlib import Path

# the project's packages, beside each other in one source tree or one site-packages
PROJECT_PACKAGES = ("reach", "testbed")


def kernel_digest(root):
    """Hex digest over the kernel sources (the .py files that import numba) of the
    project's packages under root, with their paths relative to root."""
    h = hashlib.sha256()
    for package in PROJECT_PACKAGES:
        for path in sorted((Path(root) / package).rglob("*.py")):
            text = path.read_bytes()
            if b"numba" in text:
                h.update(path.relative_to(root).as_posix().encode() + b"\0" + text + b"\0")
    return h.hexdigest()


def configure():
    """Point numba's cache at the folder of these kernels, unless NUMBA_CACHE_DIR is set.
    numba reads the setting as it defines each cached function: set in the environment
    before numba is imported (worker processes inherit it), and in numba's configuration
    too when it was imported first (reach's kernels, if reach came first, stay where numba
    put them)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    root = Path(__file__).resolve().parent.parent
    base = Path(os.environ.get("GLIDEBACK_CACHE") or Path.home() / ".cache" / "glideback")
    folder = str(base / "numba" / kernel_digest(root)[:16])
    os.environ["NUMBA_CACHE_DIR"] = folder
    if "numba" in sys.modules:
        sys.modules["numba"].config.CACHE_DIR = folder
