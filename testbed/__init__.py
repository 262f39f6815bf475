"""testbed: the RLV glide-back application of reach (envelope, controller, JSBSim flights, campaigns)."""

# numba's cache folder, one per content of the project's kernels, before any kernel is defined
from testbed import compiled_cache as _compiled_cache

_compiled_cache.configure()
