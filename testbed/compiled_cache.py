"""Where numba keeps its compiled code: one folder per content of the project's kernels.

Why: numba's on-disk cache checks only the source file of the function it caches, not
those of the functions it calls, which it compiles into it (nor the module constants it
freezes into it). A kernel edited in one module (testbed/energy_read.py) left the cached
code of its callers in another (testbed/safety.py) running the old kernel: a 200-run
campaign flew the old plan, row for row, while the edited module's own functions had the
new one. So, unless the user sets NUMBA_CACHE_DIR, the cache is a folder named by a hash
of the project's kernel sources, under $GLIDEBACK_CACHE (default ~/.cache/glideback,
beside the envelopes)/numba: an edited kernel compiles everything afresh once (a few
minutes), an edit elsewhere (the campaign, the report, the CLI) changes nothing. The
kernel sources are the modules of reach and testbed that import numba and, transitively,
the project modules they import (testbed/units.py's constants among them). The folders
of earlier kernels stay until deleted.

Pure standard library, run from testbed/__init__.py: no numba import here, so that a
campaign worker can still set its thread count before numba starts (campaign._init_worker).
"""

import hashlib
import os
import re
import sys
import tempfile
import warnings
from pathlib import Path

# the project's packages, beside each other in one source tree or one site-packages
PROJECT_PACKAGES = ("reach", "testbed")
# set with NUMBA_CACHE_DIR by configure(): a NUMBA_CACHE_DIR equal to it was not the user's,
# and a child process (a campaign worker) computes its folder again from the sources it runs
AUTO_MARKER = "GLIDEBACK_NUMBA_CACHE_AUTO"


# import statements at the start of a line: "import a.b, c" and "from a.b import c, (d, e)"
_IMPORT = re.compile(r"^[ \t]*(?:import[ \t]+([\w., \t]+)|from[ \t]+([\w.]+)[ \t]+import[ \t]+(\([^)]*\)|[^\n#]+))",
                     re.MULTILINE)


def project_imports(path, root):
    """(whether path imports numba, the project modules under root it imports), from its
    import statements (a regular expression: parsing every file took 0.27 s a process)."""
    uses_numba, modules = False, set()
    for plain, source, names in _IMPORT.findall(path.read_text(encoding="utf-8")):
        if plain:
            found = [n.split(" as ")[0].strip() for n in plain.split(",")]
        else:
            found = [source] + [f"{source}.{n.split(' as ')[0].strip()}" for n in names.strip("()").split(",")]
        for name in filter(None, found):
            uses_numba |= name == "numba" or name.startswith("numba.")
            module = root / (name.replace(".", "/") + ".py")
            if name.split(".")[0] in PROJECT_PACKAGES and module.is_file():
                modules.add(module)
    return uses_numba, modules


def kernel_sources(root):
    """The kernel sources of the project's packages under root (module docstring), sorted."""
    root = Path(root)
    found = {path: project_imports(path, root) for package in PROJECT_PACKAGES for path in (root / package).rglob("*.py")}
    return sorted(reachable([path for path, (uses_numba, _modules) in found.items() if uses_numba],
                            lambda path: found[path][1]))


def reachable(starts, imports_of):
    """The modules reachable from starts (themselves included) through imports_of(path):
    the project modules a module imports (project_imports' second item, or a subset of it)."""
    seen, todo = set(starts), list(starts)
    while todo:
        for module in imports_of(todo.pop()):
            if module not in seen:
                seen.add(module)
                todo.append(module)
    return seen


def kernel_digest(root):
    """Hex digest over the kernel sources under root, with their paths relative to root."""
    h = hashlib.sha256()
    for path in kernel_sources(root):
        h.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def _writable(folder):
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            return True
    except OSError:
        return False


def configure():
    """Point numba's cache at the folder of these kernels, unless the user set
    NUMBA_CACHE_DIR. numba reads the setting as it defines each cached function: set in
    the environment before numba is imported (child processes inherit it, and compute it
    again), and in numba's configuration too when numba was imported first (reach's
    kernels, if reach came first, stay where numba put them). A folder that cannot be
    written (a read-only home) gives way, with a warning, to one in the temporary folder:
    numba would otherwise fall back to __pycache__, and to its stale callers."""
    if os.environ.get("NUMBA_CACHE_DIR") and os.environ.get("NUMBA_CACHE_DIR") != os.environ.get(AUTO_MARKER):
        return
    root = Path(__file__).resolve().parent.parent
    digest = kernel_digest(root)[:16]
    try:
        base = Path(os.environ.get("GLIDEBACK_CACHE") or Path.home() / ".cache" / "glideback").resolve()
    except RuntimeError:  # no home folder for this user
        base = None
    folder = base / "numba" / digest if base is not None else None
    if folder is None or not _writable(folder):
        fallback = Path(tempfile.gettempdir()) / f"glideback-numba-{os.getuid()}" / digest
        warnings.warn(f"{folder or '~/.cache/glideback'}: numba's cache folder cannot be written; using {fallback} "
                      "(set GLIDEBACK_CACHE or NUMBA_CACHE_DIR to choose another)", RuntimeWarning, stacklevel=2)
        folder = fallback
    os.environ["NUMBA_CACHE_DIR"] = os.environ[AUTO_MARKER] = str(folder)
    if "numba" in sys.modules:
        sys.modules["numba"].config.CACHE_DIR = str(folder)
