"""Face counts from a mesh file's header, read before the body (planner.scene.mesh_io).

A file far over ``SceneLimits.max_faces`` must be refused before it is read whole (a 250 MB STL
took 30 s and 1.4 GB before the limit refused it). Where the format states its size up front,
``header_face_count`` reads only the first bytes:

- binary STL: the uint32 triangle count after the 80-byte header (trusted only when the file
  size is exactly 84 + 50 n, the binary layout; otherwise it is an ASCII STL, which has no count);
- PLY (ASCII or binary): ``element face N`` in the text header before ``end_header``;
- OFF: the ``n_vertices n_faces n_edges`` line after the ``OFF`` keyword (comments skipped).

A face of a PLY or OFF file may be a polygon of more than three corners, so the header count is a
lower bound on the triangles: a count over the limit is always over. Other formats (OBJ, glTF)
return None and are counted after loading.
"""

from __future__ import annotations

import re
import struct
from pathlib import Path

_STL_HEADER = 80
_STL_RECORD = 50
_HEAD_BYTES = 65536
_PLY_FACE = re.compile(rb"^element\s+face\s+(\d+)\s*$", re.MULTILINE)


def header_face_count(path: str | Path, ext: str) -> int | None:
    """The face count the file's header states, or None when the format has none (or the
    header does not say). ``ext``: the lower-case extension with its dot. Raises OSError."""
    p = Path(path)
    if ext == ".stl":
        return _stl_count(p)
    with p.open("rb") as f:
        head = f.read(_HEAD_BYTES)
    if ext == ".ply":
        return _ply_count(head)
    if ext == ".off":
        return _off_count(head)
    return None


def _stl_count(p: Path) -> int | None:
    size = p.stat().st_size
    with p.open("rb") as f:
        head = f.read(_STL_HEADER + 4)
    if len(head) < _STL_HEADER + 4:
        return None
    (n,) = struct.unpack("<I", head[_STL_HEADER:])
    if size == _STL_HEADER + 4 + _STL_RECORD * n:
        return int(n)
    return None  # ASCII STL (or a truncated binary one, which the parser refuses)


def _ply_count(head: bytes) -> int | None:
    if not head.startswith(b"ply"):
        return None
    end = head.find(b"end_header")
    header = head if end < 0 else head[:end]
    m = _PLY_FACE.search(header.replace(b"\r\n", b"\n"))
    return int(m.group(1)) if m else None


def _off_count(head: bytes) -> int | None:
    lines = [ln.split(b"#", 1)[0].strip() for ln in head.splitlines()]
    words: list[bytes] = []
    for ln in lines:
        words += ln.split()
        if len(words) >= 4:
            break
    if not words or not words[0].endswith(b"OFF"):
        return None
    counts = words[1:4]
    if len(counts) < 2 or not all(w.isdigit() for w in counts[:2]):
        return None
    return int(counts[1])
