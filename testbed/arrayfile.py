"""Array files: an .npz (a zip of .npy members, stored, not compressed) in which every
member's array data starts on an ALIGN-byte boundary of the file, so that a reader maps
the arrays instead of copying them into memory.

Why: each campaign worker loads the envelope, 450 MB on quickstart.toml, and np.load
copied all of it (1 to 1.5 s of a worker's start-up, and one copy per worker). Mapped
copy-on-write, the arrays are views of the page cache, shared between the processes that
map the same file; a page is read when first touched. np.load reads these files as any
.npz, and `read` reads any .npz np.savez wrote (its members are not aligned: copied).
Never unpickles: object arrays are refused.
"""

import mmap
import struct
import zipfile

import numpy as np

ALIGN = 64  # bytes: numpy's own alignment of the data within an .npy
_PAD_ID = 0xD935  # extra-field id of the padding (the id Android's zipalign uses)
_LOCAL_HEADER = struct.Struct("<4s22xHH")  # signature, ..., file name length, extra length
_ZIP64_EXTRA = 20  # bytes zipfile adds to a local header of a member written as ZIP64
_ZIP64_FROM = 2**31 - 2**20  # bytes of a member from which it is written as ZIP64 (under zipfile's limit)


def write(fileobj, arrays):
    """Write {name: array} to the binary file object (seekable, at its start) as an .npz of
    stored members `name.npy`, each one's data on an ALIGN-byte boundary: the local header
    of each member carries a padding extra field of the length that puts it there."""
    with zipfile.ZipFile(fileobj, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
        for name, array in arrays.items():
            array = np.asanyarray(array)
            if array.dtype.hasobject:
                raise ValueError(f"array {name}: object arrays are not stored (they would need pickling)")
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_STORED
            zip64 = array.nbytes >= _ZIP64_FROM
            # the .npy header is a multiple of ALIGN bytes, so aligning its start aligns the data
            start = fileobj.tell() + _LOCAL_HEADER.size + len(info.filename.encode()) + 4 + zip64 * _ZIP64_EXTRA
            pad = -start % ALIGN
            info.extra = struct.pack("<HH", _PAD_ID, pad) + bytes(pad)
            with zf.open(info, "w", force_zip64=zip64) as member:
                np.lib.format.write_array(member, array, allow_pickle=False)


def read(path):
    """{name: array} of the .npz at path: the stored members whose data lies on an
    ALIGN-byte boundary (as `write` leaves them) mapped copy-on-write from the file (writes
    stay in this process), the others read, and all of them where the file cannot be
    mapped. Raises (zipfile.BadZipFile, ValueError, OSError) on a damaged file."""
    arrays = {}
    with open(path, "rb") as f, zipfile.ZipFile(f) as zf:
        try:
            mapped = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_COPY)
        except OSError:  # a file system that cannot map files: every member read
            mapped = None
        for info in zf.infolist():
            name = info.filename.removesuffix(".npy")
            stored = mapped is not None and info.compress_type == zipfile.ZIP_STORED
            array = _mapped_member(f, mapped, info) if stored else None
            if array is None:
                with zf.open(info) as member:
                    array = np.lib.format.read_array(member, allow_pickle=False)
            arrays[name] = array
    return arrays


def _mapped_member(f, mapped, info):
    """The member's array as a view of `mapped`, or None where it cannot be one (its data
    not aligned, Fortran order, items of no size, a header version this reader does not
    parse)."""
    f.seek(info.header_offset)
    signature, name_length, extra_length = _LOCAL_HEADER.unpack(f.read(_LOCAL_HEADER.size))
    if signature != b"PK\x03\x04":
        raise ValueError(f"member {info.filename}: bad local header")
    member_start = info.header_offset + _LOCAL_HEADER.size + name_length + extra_length  # the .npy's first byte
    f.seek(member_start)
    version = np.lib.format.read_magic(f)
    if version not in ((1, 0), (2, 0)):
        return None
    header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
    shape, fortran, dtype = header(f)
    start = f.tell()
    if dtype.hasobject:
        raise ValueError(f"member {info.filename}: object arrays are refused (they would need unpickling)")
    if fortran or start % ALIGN or dtype.itemsize == 0:
        return None
    count = int(np.prod(shape, dtype=np.int64))
    if start + count * dtype.itemsize > member_start + info.file_size:
        raise ValueError(f"member {info.filename}: its data is shorter than its header says")
    return np.frombuffer(mapped, dtype=dtype, count=count, offset=start).reshape(shape)
