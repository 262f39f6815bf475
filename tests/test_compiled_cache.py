"""numba's cache folder: one per content of the project's kernels (testbed.compiled_cache),
so that an edited kernel is recompiled in its callers in other modules too."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from testbed.compiled_cache import AUTO_MARKER, kernel_digest, kernel_sources

ROOT = Path(__file__).resolve().parent.parent


def _write(root, files):
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


TREE = {
    "reach/kernel.py": "import numba as nb\nfrom testbed.units import K\n",
    "testbed/units.py": "K = 1.0\n",  # a constant a kernel freezes into its code
    "testbed/other.py": "from testbed import (units,\n    kernel2)\n",  # imports numba nowhere
    "testbed/kernel2.py": "from numba import njit\n",
    "testbed/cli.py": "# numba named in a comment only\nimport testbed.other\n",
}


def test_the_kernel_sources_are_the_numba_modules_and_what_they_import(tmp_path):
    _write(tmp_path, TREE)
    names = [p.relative_to(tmp_path).as_posix() for p in kernel_sources(tmp_path)]
    assert names == ["reach/kernel.py", "testbed/kernel2.py", "testbed/units.py"]
    assert "testbed/safety.py" in {p.relative_to(ROOT).as_posix() for p in kernel_sources(ROOT)}
    assert "testbed/campaign.py" not in {p.relative_to(ROOT).as_posix() for p in kernel_sources(ROOT)}


@pytest.mark.parametrize("edited, changes", [("testbed/units.py", True), ("reach/kernel.py", True),
                                             ("testbed/cli.py", False), ("testbed/other.py", False)])
def test_the_digest_follows_the_kernel_sources_only(tmp_path, edited, changes):
    _write(tmp_path, TREE)
    first = kernel_digest(tmp_path)
    _write(tmp_path, {edited: TREE[edited] + "X = 2\n"})
    assert (kernel_digest(tmp_path) != first) == changes


def _cache_dir_in_a_fresh_process(**env):
    """(numba's CACHE_DIR, stderr) in a new interpreter that imports testbed and compiles
    one small kernel, with env added to this environment, less its NUMBA_CACHE_DIR and
    marker unless env gives them."""
    base = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", AUTO_MARKER)}
    script = ("import numpy as np, testbed, numba\nfrom testbed.aero import segment\n"
              "segment(np.array([0.0, 1.0]), 0.5)\nprint(numba.config.CACHE_DIR)")
    out = subprocess.run([sys.executable, "-c", script], cwd=ROOT, env={**base, **env}, capture_output=True,
                         text=True, check=True)
    return Path(out.stdout.strip()), out.stderr


def test_compiled_code_is_kept_in_the_folder_of_these_kernels(tmp_path):
    folder, _err = _cache_dir_in_a_fresh_process(GLIDEBACK_CACHE=str(tmp_path))
    assert folder == tmp_path / "numba" / kernel_digest(ROOT)[:16]
    assert any(folder.rglob("aero.segment-*.nbi"))  # the kernel's index landed there
    # a child process given the folder chosen for its parent computes it again
    again, _err = _cache_dir_in_a_fresh_process(GLIDEBACK_CACHE=str(tmp_path), NUMBA_CACHE_DIR="/elsewhere",
                                                **{AUTO_MARKER: "/elsewhere"})
    assert again == folder


def test_a_numba_cache_dir_set_by_the_user_is_kept(tmp_path):
    mine = tmp_path / "mine"
    folder, _err = _cache_dir_in_a_fresh_process(NUMBA_CACHE_DIR=str(mine), GLIDEBACK_CACHE=str(tmp_path))
    assert folder == mine and not (tmp_path / "numba").exists()


def test_a_cache_folder_that_cannot_be_made_gives_way_to_a_temporary_one(tmp_path):
    (tmp_path / "a-file").write_text("")  # a folder cannot be made under a file (not even by root)
    folder, err = _cache_dir_in_a_fresh_process(GLIDEBACK_CACHE=str(tmp_path / "a-file"))
    assert "cannot be written" in err and folder.name == kernel_digest(ROOT)[:16]
    assert folder.parent.name == f"glideback-numba-{os.getuid()}"
