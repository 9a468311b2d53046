"""Builds the small seed corpora in fuzz/corpus/ from ../shared/data (run
from the repository root: python3 fuzz/make_seeds.py). The seeds are kept
small so the repository stays small; fuzz/run.sh also passes the full shared
files as extra, read-only seeds."""
import io
import json
import struct
import sys
import zipfile
from pathlib import Path

root = Path(__file__).resolve().parent
data = Path(sys.argv[1] if len(sys.argv) > 1 else root.parent.parent / "shared/data")
out = root / "corpus"


def put(target, name, blob):
    d = out / target
    d.mkdir(parents=True, exist_ok=True)
    (d / name).write_bytes(blob)


def dfmf(model, dirs, w, h, u, sxv, scalar="<f", rotations=True):
    """A DFMF file like the shared one (version 4, R, G, B), K = len(u[c][0])."""
    meta = struct.pack("<I", 4) + bytes(240) + bytes(16) + struct.pack("<II", 0, 0) + struct.pack("<I", 3)
    for c in "RGB":
        meta += struct.pack("<I", 1) + c.encode()
    b = b"!DFMF08FC" + (b"R" if rotations else b"") + struct.pack("<I", len(meta) + 4) + meta
    b += struct.pack("<I", len(dirs))
    for t, p in dirs:
        b += struct.pack("<ffI", t, p, len(dirs)) + b"".join(struct.pack("<ff", *d) for d in dirs)
    b += struct.pack("<II", w, h) + (struct.pack("<I", 0) if rotations else b"")
    k = len(u[0][0])
    b += struct.pack("<Ii", k, model) + bytes(48)
    size = struct.calcsize(scalar)
    for c in range(3):
        b += struct.pack("<BIII", size, k, len(dirs) ** 2, w * h)
        b += struct.pack(f"<{k}{scalar[1]}", *([1.0] * k))
        for row in u[c] + sxv[c]:
            b += struct.pack(f"<{k}{scalar[1]}", *row)
    return b


two = [(0.0, 0.0), (0.5, 1.0)]
put("ubo2014", "rgb-f32", dfmf(0, two, 2, 2, [[[1.0, 0.5]] * 4] * 3, [[[0.2, 0.1]] * 4] * 3))
put("ubo2014", "logyuv-half", dfmf(11, two, 2, 1, [[[1.0]] * 4] * 3, [[[-1.0], [0.5]]] * 3, scalar="<e"))
put("ubo2014", "plain-signature", dfmf(0, [(0.0, 0.0)], 1, 1, [[[2.0]]] * 3, [[[0.5]]] * 3, rotations=False))

zips = {}
for name in ("leather-dark-32.ubo2003.zip", "weave-gold-16.exr.zip"):
    with zipfile.ZipFile(data / name) as z:
        files = [n for n in z.namelist() if not n.endswith("/")]
        zips[name] = [(n, z.read(n)) for n in files[:3]]
for name, entries in zips.items():
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for n, blob in entries:
            z.writestr(n, blob)
    put("archive_zip", name, buf.getvalue())
    put("slice_archive", name, buf.getvalue())
    put("image_codecs", name.split(".")[0] + "." + entries[0][0].rsplit(".", 1)[1], entries[0][1])

put("plan_json", "named", json.dumps({"layout": "ubo2003", "pairs": [[0, 0], [0, 5], [7, 9], [40, 40], [80, 3]]}).encode())
put("plan_json", "explicit", json.dumps({
    "layout": {"name": "tiny", "directions": [{"theta_deg": 0, "phi_deg": 0}, {"theta_deg": 30, "phi_deg": 0},
                                               {"theta_deg": 30, "phi_deg": 120}, {"theta_deg": 30, "phi_deg": 240}]},
    "pairs": [[0, 0], [1, 2], [3, 3], [2, 1]], "specular_preinterpolation": True}).encode())

tile = b"BTFTILE1" + struct.pack("<6I", 0, 0, 2, 2, 3, 3) + struct.pack("<36f", *[0.1 * i for i in range(36)])
put("cluster_objects", "tile-input", tile)
put("cluster_objects", "manifest", json.dumps({
    "format": "btf-cluster-manifest", "format_version": 2, "software_version": "0.1.0", "job_id": "j",
    "state": "running", "layout": "ubo2003", "directions": 81, "image_width": 2, "image_height": 2,
    "tile_size": 2, "grid_rows": 1, "grid_cols": 1, "plan_key": "plan.json", "plan_blake3": "0" * 64,
    "pairs_planned": 3, "settings": {"interpolation": "cubic", "outside_hull": "error", "clamp": "sample-range",
                                     "tile_compression": "rle"},
    "max_attempts": 3, "tile_encoding": "", "input": "in.zip", "ingest_s": 0.1,
    "tiles": [{"row": 0, "col": 0, "x": 0, "y": 0, "width": 2, "height": 2, "input_key": "input/r0_c0.tile",
               "input_blake3": "0" * 64, "output_key": "tiles/r0_c0.exr"}]}).encode())
# A tiny basis file (planner/src/basis/format.rs): 5 directions, 25 pairs, 2 vectors.
basis_dirs = [{"theta_deg": 0.0, "phi_deg": 0.0}] + [{"theta_deg": 45.0, "phi_deg": 90.0 * i} for i in range(4)]
basis_header = json.dumps({"layout": {"name": "rings", "directions": basis_dirs}, "pairs": 25, "k": 2,
                           "singular_values": [2.0, 1.0], "provenance": {"seed": "fuzz"}}).encode()
put("cluster_objects", "basis", b"BTFBASIS" + struct.pack("<II", 1, len(basis_header)) + basis_header
    + b"".join(struct.pack("<f", 0.1 * i) for i in range(50)))
print(f"seeds in {out}: " + ", ".join(f"{d.name} {sum(f.stat().st_size for f in d.iterdir())} B" for d in sorted(out.iterdir())))
