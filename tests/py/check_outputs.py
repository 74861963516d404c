#!/usr/bin/env python3
"""Check the HDF5 snapshots and VTK files of a jamdem run folder.

Usage: python3 tests/py/check_outputs.py RUN_DIR [--allow-empty]

Checks:
  * every RUN_DIR/snapshots/*.h5 opens with h5py, has the root attributes
    step/time/jamdem_version, and the /particles and /contacts datasets with
    consistent shapes (N, N x 3, M x 2, M x 3), finite float values, positive
    radii and contact pairs that name particle ids present in the file;
  * every .vtu under RUN_DIR parses as VTK XML, and each DataArray holds as
    many values as NumberOfPoints / NumberOfCells (times components) implies;
    cell connectivity stays within the points; float values are finite;
  * every .pvd under RUN_DIR references files that exist, with
    non-decreasing timesteps;
  * if the python `vtk` module is importable, each .vtu is also read with
    vtkXMLUnstructuredGridReader and its point count compared.

Prints one summary line; exits 1 if any problem was found (or, unless
--allow-empty is given, if the folder holds no outputs at all), 2 on bad usage.
"""

import argparse
import base64
import math
import struct
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

try:
    import numpy as np
except ImportError:  # pragma: no cover - numpy is needed by h5py anyway
    np = None

try:
    import h5py
except ImportError:
    h5py = None

try:
    import vtk  # type: ignore

    HAVE_VTK = True
except Exception:  # the module may be missing or fail to load its libraries
    HAVE_VTK = False


class Report:
    """Collects problems and notes while the checks run."""

    def __init__(self):
        self.problems = []
        self.notes = []

    def bad(self, where, msg):
        self.problems.append(f"{where}: {msg}")

    def note(self, where, msg):
        self.notes.append(f"{where}: {msg}")


# --------------------------------------------------------------------- HDF5

PARTICLE_SETS = {  # name -> trailing shape (after N)
    "id": (),
    "position": (3,),
    "velocity": (3,),
    "angular_velocity": (3,),
    "radius": (),
    "material": (),
    "kind": (),
}
CONTACT_SETS = {"pairs": (2,), "force": (3,), "point": (3,)}


def check_h5(path, rep):
    where = str(path)
    try:
        f = h5py.File(path, "r")
    except Exception as e:
        rep.bad(where, f"h5py cannot open: {e}")
        return
    with f:
        for attr in ("step", "time", "jamdem_version"):
            if attr not in f.attrs:
                rep.bad(where, f"missing root attribute {attr!r}")
        if "time" in f.attrs:
            t = float(f.attrs["time"])
            if not math.isfinite(t):
                rep.bad(where, f"time attribute is not finite ({t})")
        if "step" in f.attrs and int(f.attrs["step"]) < 0:
            rep.bad(where, "step attribute is negative")

        n = check_group(f, "particles", PARTICLE_SETS, where, rep)
        m = check_group(f, "contacts", CONTACT_SETS, where, rep)

        if n is not None and "particles/radius" in f:
            r = f["particles/radius"][()]
            if r.size and not (r > 0).all():
                rep.bad(where, "particles/radius has non-positive values")
        if n is not None and "particles/id" in f:
            ids = f["particles/id"][()]
            if len(np.unique(ids)) != len(ids):
                rep.bad(where, "particles/id has duplicates")
            if m and "contacts/pairs" in f:
                pairs = f["contacts/pairs"][()]
                unknown = np.setdiff1d(pairs.ravel(), ids)
                if unknown.size:
                    rep.bad(where, f"contacts/pairs names ids not in particles/id: {unknown[:5].tolist()}")
                if (pairs[:, 0] == pairs[:, 1]).any():
                    rep.bad(where, "contacts/pairs has a particle in contact with itself")


def check_group(f, group, sets, where, rep):
    """Check one group's datasets share a leading length; return it (or None)."""
    if group not in f:
        rep.bad(where, f"missing group /{group}")
        return None
    g = f[group]
    if not isinstance(g, h5py.Group):
        rep.bad(where, f"/{group} is not a group")
        return None
    count = None
    if "count" in g.attrs:
        count = int(g.attrs["count"])
    missing = [name for name in sets if name not in g]
    if missing:
        # An empty group documented by count == 0 is an acceptable layout.
        if count == 0 and len(missing) == len(sets):
            return 0
        rep.bad(where, f"/{group} lacks datasets {missing}")
    length = None
    for name, tail in sets.items():
        if name not in g:
            continue
        ds = g[name]
        full = f"/{group}/{name}"
        if not isinstance(ds, h5py.Dataset):
            rep.bad(where, f"{full} is not a dataset")
            continue
        shape = ds.shape
        if shape is None or len(shape) != 1 + len(tail) or tuple(shape[1:]) != tail:
            rep.bad(where, f"{full} has shape {shape}, expected (n, {', '.join(map(str, tail))})".replace(", )", ")"))
            continue
        if length is None:
            length = shape[0]
        elif shape[0] != length:
            rep.bad(where, f"{full} has {shape[0]} rows, other /{group} datasets have {length}")
        kind = ds.dtype.kind
        if kind == "f":
            data = ds[()]
            if data.size and not np.isfinite(data).all():
                bad = int((~np.isfinite(data)).sum())
                rep.bad(where, f"{full} has {bad} non-finite values")
        elif kind not in "iu":
            rep.bad(where, f"{full} has dtype {ds.dtype}, expected a number type")
    if count is not None and length is not None and count != length:
        rep.bad(where, f"/{group} count attribute {count} != dataset length {length}")
    return length


# ---------------------------------------------------------------------- VTK

VTK_SIZES = {
    "Int8": ("b", 1), "UInt8": ("B", 1), "Int16": ("h", 2), "UInt16": ("H", 2),
    "Int32": ("i", 4), "UInt32": ("I", 4), "Int64": ("q", 8), "UInt64": ("Q", 8),
    "Float32": ("f", 4), "Float64": ("d", 8),
}


def array_values(da, header_type, where, rep):
    """Return the values of a DataArray as a list of floats, or None if unreadable."""
    fmt = da.get("format", "ascii")
    ty = da.get("type")
    if ty not in VTK_SIZES:
        rep.bad(where, f"DataArray {da.get('Name')!r} has unknown type {ty!r}")
        return None
    text = da.text or ""
    if fmt == "ascii":
        try:
            return [float(tok) for tok in text.split()]
        except ValueError as e:
            rep.bad(where, f"DataArray {da.get('Name')!r}: unparsable value ({e})")
            return None
    if fmt == "binary":
        try:
            raw = base64.b64decode("".join(text.split()), validate=True)
        except Exception as e:
            rep.bad(where, f"DataArray {da.get('Name')!r}: bad base64 ({e})")
            return None
        hcode, hsize = ("Q", 8) if header_type == "UInt64" else ("I", 4)
        if len(raw) < hsize:
            rep.bad(where, f"DataArray {da.get('Name')!r}: binary block shorter than its header")
            return None
        (nbytes,) = struct.unpack("<" + hcode, raw[:hsize])
        body = raw[hsize:hsize + nbytes]
        code, size = VTK_SIZES[ty]
        if len(body) != nbytes or nbytes % size:
            rep.bad(where, f"DataArray {da.get('Name')!r}: header says {nbytes} bytes, block holds {len(raw) - hsize}")
            return None
        return [float(x) for x in struct.unpack(f"<{nbytes // size}{code}", body)]
    rep.note(where, f"DataArray {da.get('Name')!r} uses format {fmt!r}; not checked")
    return None


def check_array(da, rows, header_type, where, rep):
    name = da.get("Name")
    comps = int(da.get("NumberOfComponents", "1"))
    vals = array_values(da, header_type, where, rep)
    if vals is None:
        return None
    if len(vals) != rows * comps:
        rep.bad(where, f"DataArray {name!r} holds {len(vals)} values, expected {rows} x {comps}")
    if da.get("type", "").startswith("Float") and not all(math.isfinite(v) for v in vals):
        rep.bad(where, f"DataArray {name!r} has non-finite values")
    return vals


def check_vtu(path, rep):
    where = str(path)
    try:
        root = ET.parse(path).getroot()
    except Exception as e:
        rep.bad(where, f"not well-formed XML: {e}")
        return
    if root.tag != "VTKFile" or root.get("type") != "UnstructuredGrid":
        rep.bad(where, f"root is <{root.tag} type={root.get('type')!r}>, expected VTKFile UnstructuredGrid")
        return
    if root.get("byte_order") not in ("LittleEndian", "BigEndian"):
        rep.bad(where, f"bad byte_order {root.get('byte_order')!r}")
    header_type = root.get("header_type", "UInt32")
    pieces = root.findall("./UnstructuredGrid/Piece")
    if not pieces:
        rep.bad(where, "no UnstructuredGrid/Piece")
    total_points = 0
    for piece in pieces:
        try:
            npts = int(piece.get("NumberOfPoints"))
            ncells = int(piece.get("NumberOfCells"))
        except (TypeError, ValueError):
            rep.bad(where, "Piece lacks integer NumberOfPoints/NumberOfCells")
            continue
        total_points += npts
        pts = piece.findall("./Points/DataArray")
        if len(pts) != 1:
            rep.bad(where, f"Piece has {len(pts)} Points arrays, expected 1")
        else:
            if pts[0].get("NumberOfComponents") != "3":
                rep.bad(where, "Points array does not have 3 components")
            check_array(pts[0], npts, header_type, where, rep)
        for da in piece.findall("./PointData/DataArray"):
            check_array(da, npts, header_type, where, rep)
        for da in piece.findall("./CellData/DataArray"):
            check_array(da, ncells, header_type, where, rep)
        cells = {da.get("Name"): da for da in piece.findall("./Cells/DataArray")}
        for need in ("connectivity", "offsets", "types"):
            if need not in cells:
                rep.bad(where, f"Cells lacks a {need!r} array")
        if all(k in cells for k in ("connectivity", "offsets", "types")):
            offsets = check_array(cells["offsets"], ncells, header_type, where, rep)
            check_array(cells["types"], ncells, header_type, where, rep)
            conn = array_values(cells["connectivity"], header_type, where, rep)
            if offsets is not None and conn is not None:
                if offsets and (any(b < a for a, b in zip(offsets, offsets[1:])) or offsets[0] < 0):
                    rep.bad(where, "cell offsets are not non-decreasing")
                expect = int(offsets[-1]) if offsets else 0
                if len(conn) != expect:
                    rep.bad(where, f"connectivity holds {len(conn)} entries, offsets end at {expect}")
                if conn and (min(conn) < 0 or max(conn) >= npts):
                    rep.bad(where, f"connectivity indexes outside 0..{npts - 1}")
    if HAVE_VTK:
        check_with_vtk(path, total_points, rep)


def check_with_vtk(path, npts, rep):
    reader = vtk.vtkXMLUnstructuredGridReader()
    errors = []
    # With an observer, VTK hands its error messages to us instead of printing them.
    reader.AddObserver("ErrorEvent", lambda obj, event: errors.append(event))
    reader.SetFileName(str(path))
    reader.Update()
    if errors:
        rep.bad(str(path), f"vtkXMLUnstructuredGridReader reported {len(errors)} error(s)")
    out = reader.GetOutput()
    got = out.GetNumberOfPoints() if out is not None else -1
    if got != npts:
        rep.bad(str(path), f"vtkXMLUnstructuredGridReader reads {got} points, file declares {npts}")


def check_pvd(path, rep):
    where = str(path)
    try:
        root = ET.parse(path).getroot()
    except Exception as e:
        rep.bad(where, f"not well-formed XML: {e}")
        return 0
    if root.tag != "VTKFile" or root.get("type") != "Collection":
        rep.bad(where, "root is not <VTKFile type=\"Collection\">")
        return 0
    sets = root.findall("./Collection/DataSet")
    last = -math.inf
    for ds in sets:
        f = ds.get("file")
        if not f:
            rep.bad(where, "DataSet without a file attribute")
            continue
        if not (path.parent / f).is_file():
            rep.bad(where, f"references missing file {f}")
        try:
            t = float(ds.get("timestep", "nan"))
        except ValueError:
            t = math.nan
        if not math.isfinite(t):
            rep.bad(where, f"DataSet {f} has a bad timestep {ds.get('timestep')!r}")
        elif t < last:
            rep.bad(where, f"timestep of {f} ({t}) goes back from {last}")
        else:
            last = t
    return len(sets)


# --------------------------------------------------------------------- main

def main(argv=None):
    ap = argparse.ArgumentParser(description="Check a jamdem run folder's HDF5 and VTK outputs.")
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--allow-empty", action="store_true", help="do not fail when no output files are found")
    args = ap.parse_args(argv)
    run = args.run_dir
    if not run.is_dir():
        print(f"check_outputs: {run} is not a folder", file=sys.stderr)
        return 2

    rep = Report()
    h5_files = sorted((run / "snapshots").glob("*.h5"))
    vtu_files = sorted(run.rglob("*.vtu"))
    pvd_files = sorted(run.rglob("*.pvd"))
    for leftover in sorted(run.rglob("*.tmp")):
        rep.note(str(leftover), "leftover temporary file (interrupted write?)")

    if h5_files and h5py is None:
        rep.bad(str(run), "h5py is not importable; cannot check snapshots")
    elif h5_files:
        for p in h5_files:
            check_h5(p, rep)
    for p in vtu_files:
        check_vtu(p, rep)
    n_entries = sum(check_pvd(p, rep) for p in pvd_files)

    if not (h5_files or vtu_files or pvd_files) and not args.allow_empty:
        rep.bad(str(run), "no snapshots/*.h5, .vtu or .pvd files found")

    for n in rep.notes:
        print(f"note: {n}")
    for p in rep.problems:
        print(f"PROBLEM: {p}")
    status = "OK" if not rep.problems else f"FAILED ({len(rep.problems)} problems)"
    print(
        f"check_outputs: {status}: {len(h5_files)} h5, {len(vtu_files)} vtu, "
        f"{len(pvd_files)} pvd ({n_entries} entries) in {run}; "
        f"vtk reader {'used' if HAVE_VTK else 'not available'}"
    )
    return 1 if rep.problems else 0


if __name__ == "__main__":
    sys.exit(main())
