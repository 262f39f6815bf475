"""Compile a kernel template against a system's functions, with numba's on-disk cache.

numba cannot cache a function that receives jitted functions as arguments or through a closure
(the cache key changes every process), so the solver clones the template's code with its free
names (``HAM``, ``DISS``, ...) bound to the system's compiled functions as globals, under a name
derived from a hash of the sources involved. A change to the reach package or to a bound
function's module gives a new name, hence a recompile. The cache files land where numba caches:
``reach/__pycache__`` by default, where a change to a helper a system imports from another module
is not seen (clear ``__pycache__`` after editing one); with testbed imported first, in its folder
per content of the project's kernels (``testbed.compiled_cache``), which does see it.
"""

import hashlib
import inspect
import pathlib
import types

import numba as nb

_PACKAGE = pathlib.Path(__file__).resolve().parent
_built = {}


def _package_digest():
    h = hashlib.sha256()
    for path in sorted(_PACKAGE.rglob("*.py")):
        h.update(path.relative_to(_PACKAGE).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()


PACKAGE_DIGEST = _package_digest()


def _binding_key(value):
    func = getattr(value, "py_func", None)
    if func is None:
        return repr(value)
    source = pathlib.Path(inspect.getsourcefile(func)).read_bytes()
    return f"{func.__module__}.{func.__qualname__}:{hashlib.sha256(source).hexdigest()}"


def specialize(template, bindings, **jit_options):
    """``numba.njit(cache=True, **jit_options)`` of ``template`` with ``bindings`` as its globals."""
    key = hashlib.sha256(PACKAGE_DIGEST.encode())
    for name in sorted(bindings):
        key.update(f"{name}={_binding_key(bindings[name])};".encode())
    name = f"{template.__name__}_{key.hexdigest()[:16]}"
    if name not in _built:
        namespace = dict(template.__globals__, **bindings)
        clone = types.FunctionType(template.__code__, namespace, name, template.__defaults__)
        clone.__qualname__ = name
        clone.__module__ = template.__module__
        clone.__doc__ = template.__doc__
        _built[name] = nb.njit(cache=True, **jit_options)(clone)
    return _built[name]
