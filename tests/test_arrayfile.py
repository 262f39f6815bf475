"""testbed.arrayfile: .npz files whose arrays are stored aligned and read back mapped."""

import zipfile

import numpy as np
import pytest

from testbed import arrayfile

ARRAYS = {
    "slow__values": np.arange(5 * 7 * 3, dtype=np.float32).reshape(5, 7, 3) / 7.0,
    "grid_shape": np.array([5, 7, 3], dtype=np.int64),
    "lo": np.array([-1.5, 0.25]),
    "meta": np.array('{"key": "x", "levels_ft": [0.0, 40.5]}'),
    "empty": np.zeros((0, 4)),
}


def _written(tmp_path, arrays=ARRAYS):
    path = tmp_path / "a.npz"
    with open(path, "wb") as f:
        arrayfile.write(f, arrays)
    return path


def _data_offsets(path):
    """{member: the file offset of its array data}, parsed independently of arrayfile."""
    offsets = {}
    raw = path.read_bytes()
    with zipfile.ZipFile(path) as zf:
        for info in zf.infolist():
            at = info.header_offset
            start = at + 30 + int.from_bytes(raw[at + 26:at + 28], "little") + int.from_bytes(raw[at + 28:at + 30], "little")
            header_length = int.from_bytes(raw[start + 8:start + 10], "little")  # .npy version 1.0
            offsets[info.filename] = start + 10 + header_length
    return offsets


def test_the_arrays_come_back_equal_mapped_and_np_load_reads_the_file(tmp_path):
    path = _written(tmp_path)
    assert all(offset % arrayfile.ALIGN == 0 for offset in _data_offsets(path).values()), _data_offsets(path)
    back = arrayfile.read(path)
    with np.load(path, allow_pickle=False) as npz:
        plain = {k: npz[k] for k in npz.files}
    for name, array in ARRAYS.items():
        for got in (back[name], plain[name]):
            assert got.dtype == array.dtype and got.shape == array.shape and np.array_equal(got, array), name
        if array.size:
            assert back[name].ctypes.data % arrayfile.ALIGN == 0 and back[name].flags.c_contiguous, name


def test_a_mapped_array_is_copy_on_write(tmp_path):
    path = _written(tmp_path)
    before = path.read_bytes()
    back = arrayfile.read(path)
    back["slow__values"][0, 0, 0] = 99.0
    assert path.read_bytes() == before
    assert arrayfile.read(path)["slow__values"][0, 0, 0] == ARRAYS["slow__values"][0, 0, 0]


def test_a_file_np_savez_wrote_is_read_too(tmp_path):
    path = tmp_path / "plain.npz"
    np.savez(path, **ARRAYS)
    back = arrayfile.read(path)
    assert set(back) == set(ARRAYS)
    for name, array in ARRAYS.items():
        assert back[name].dtype == array.dtype and np.array_equal(back[name], array), name


def test_a_file_that_cannot_be_mapped_is_read(tmp_path, monkeypatch):
    path = _written(tmp_path)

    def refuse(*_args, **_kwargs):
        raise OSError("no mmap on this file system")
    monkeypatch.setattr(arrayfile.mmap, "mmap", refuse)
    back = arrayfile.read(path)
    for name, array in ARRAYS.items():
        assert back[name].dtype == array.dtype and np.array_equal(back[name], array), name


def test_items_of_no_size_are_read_not_mapped(tmp_path):
    arrays = {"void": np.zeros((3,), dtype="V0"), "after": np.arange(4.0)}
    back = arrayfile.read(_written(tmp_path, arrays))
    assert back["void"].dtype == np.dtype("V0") and back["void"].shape == (3,)
    assert np.array_equal(back["after"], arrays["after"])


def test_object_arrays_are_refused_both_ways(tmp_path):
    with pytest.raises(ValueError, match="object arrays"):
        _written(tmp_path, {"bad": np.array([{"a": 1}], dtype=object)})
    path = tmp_path / "pickled.npz"
    np.savez(path, bad=np.array([{"a": 1}], dtype=object))
    with pytest.raises(ValueError, match="[Oo]bject arrays"):
        arrayfile.read(path)


def test_a_truncated_file_raises(tmp_path):
    path = _written(tmp_path)
    raw = path.read_bytes()
    offset = _data_offsets(path)["slow__values.npy"]
    path.write_bytes(raw[:offset + 40])
    with pytest.raises((zipfile.BadZipFile, ValueError, OSError)):
        arrayfile.read(path)
