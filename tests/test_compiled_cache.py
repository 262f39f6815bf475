"""numba's cache folder: one per content of the project's kernels (testbed.compiled_cache),
so that an edited kernel is recompiled in its callers in other modules too."""

import os
import subprocess
import sys
from pathlib import Path

from testbed.compiled_cache import kernel_digest

ROOT = Path(__file__).resolve().parent.parent


def _tree(root, kernel, other):
    (root / "reach").mkdir(parents=True, exist_ok=True)
    (root / "testbed").mkdir(parents=True, exist_ok=True)
    (root / "reach" / "kernel.py").write_text(f"import numba\n{kernel}\n")
    (root / "testbed" / "cli.py").write_text(other)


def test_the_digest_follows_the_kernel_sources_only(tmp_path):
    _tree(tmp_path, "A = 1", "print('x')")
    first = kernel_digest(tmp_path)
    _tree(tmp_path, "A = 1", "print('y')")  # a file without numba: not a kernel
    assert kernel_digest(tmp_path) == first
    _tree(tmp_path, "A = 2", "print('y')")
    assert kernel_digest(tmp_path) != first
    assert kernel_digest(ROOT) != kernel_digest(tmp_path)


def _cache_dir_in_a_fresh_process(tmp_path, **env):
    """numba's CACHE_DIR in a new interpreter that imports testbed and compiles one small
    kernel, with env added to (and NUMBA_CACHE_DIR removed from) this environment."""
    base = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    script = ("import numpy as np, testbed, numba\nfrom testbed.aero import segment\n"
              "segment(np.array([0.0, 1.0]), 0.5)\nprint(numba.config.CACHE_DIR)")
    out = subprocess.run([sys.executable, "-c", script], cwd=ROOT, env={**base, **env}, capture_output=True,
                         text=True, check=True)
    return Path(out.stdout.strip())


def test_compiled_code_is_kept_in_the_folder_of_these_kernels(tmp_path):
    folder = _cache_dir_in_a_fresh_process(tmp_path, GLIDEBACK_CACHE=str(tmp_path))
    assert folder == tmp_path / "numba" / kernel_digest(ROOT)[:16]
    assert any(folder.rglob("aero.segment-*.nbi"))  # the kernel's index landed there


def test_a_numba_cache_dir_set_by_the_user_is_kept(tmp_path):
    mine = tmp_path / "mine"
    assert _cache_dir_in_a_fresh_process(tmp_path, NUMBA_CACHE_DIR=str(mine), GLIDEBACK_CACHE=str(tmp_path)) == mine
    assert not (tmp_path / "numba").exists()
