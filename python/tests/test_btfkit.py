"""btfkit against the `btf` command line: the same archives, plans,
reconstructions, renders, metrics and error messages."""

import json
import threading

import numpy as np
import pytest

import btfkit


@pytest.fixture(scope="module")
def glazed(data):
    return data / "glazed-tile-32.ubo2003.zip"


@pytest.fixture(scope="module")
def archive(glazed):
    return btfkit.open(glazed)


@pytest.fixture(scope="module")
def hybrid(archive):
    return btfkit.plan(archive)


@pytest.mark.parametrize(
    "name", ["glazed-tile-32.ubo2003.zip", "glazed-tile-32.exr.zip", "weave-gold-16.K16.btf"]
)
def test_open_matches_info(data, cli, name):
    a = btfkit.open(data / name)
    info = cli.json_out("info", "--json", data / name)
    n = info["directions"]
    assert a.shape == (n, n, info["height"], info["width"], 3)
    assert a.format == info["format"]
    assert a.layout_name == info["layout"]
    assert a.image_count == info["images"]
    want = np.array([[d["theta"], d["phi"]] for d in info["direction_list"]])
    np.testing.assert_array_equal(a.layout, want)
    img = a.image(7, 13)
    assert img.shape == (info["height"], info["width"], 3) and img.dtype == np.float32
    lo, hi = info["sample_value_range"]
    # The info range is over a sample of images; one image lies inside the archive's.
    assert np.isfinite(img).all()
    assert img.min() >= min(lo, 0.0) - 1e-3 and img.max() <= hi * 4 + 1e-3


def test_tile_is_the_images_crops(archive):
    t = archive.tile(3, 5, 4, 2)
    assert t.shape == (81, 81, 2, 4, 3)
    for light, view in [(0, 0), (12, 40), (80, 80)]:
        np.testing.assert_array_equal(t[light, view], archive.image(light, view)[5:7, 3:7])


@pytest.mark.parametrize("strategy", ["hybrid", "paper", "adaptive", "uniform", "basis"])
def test_plan_matches_cli(archive, glazed, cli, tmp_path, strategy):
    args = ["plan", "--input", glazed, "--strategy", strategy]
    samples = 700 if strategy in ("uniform", "basis") else None
    if samples:
        args += ["--target-samples", samples]
    cli.run(*args, "--output", tmp_path / "cli.csv", "--format", "csv")
    p = btfkit.plan(archive, strategy=strategy, samples=samples)
    p.save(tmp_path / "py.csv")
    assert (tmp_path / "py.csv").read_text() == (tmp_path / "cli.csv").read_text()
    assert p.strategy == strategy
    assert p.pairs.shape == (len(p), 2) and p.pairs.dtype == np.int64


def test_plan_round_trip_and_directions(archive, hybrid, tmp_path):
    hybrid.save(tmp_path / "plan.json")
    doc = json.loads((tmp_path / "plan.json").read_text())
    assert [list(p) for p in hybrid.pairs] == doc["pairs"]
    again = btfkit.Plan.load(tmp_path / "plan.json")
    np.testing.assert_array_equal(again.pairs, hybrid.pairs)
    d = hybrid.directions
    lay = archive.layout
    np.testing.assert_array_equal(d[:, 0:2], lay[hybrid.pairs[:, 0]])
    np.testing.assert_array_equal(d[:, 2:4], lay[hybrid.pairs[:, 1]])
    assert doc["pair_directions"][5]["theta_v"] == d[5, 2]
    own = btfkit.Plan.from_pairs([[0, 0], [3, 4], [3, 4]], layout="ubo2003")
    assert own.pairs.tolist() == [[0, 0], [3, 4]]


def test_reconstruction_matches_cli(archive, glazed, hybrid, cli, tmp_path):
    hybrid.save(tmp_path / "plan.json")
    out = cli.json_out("reconstruct", "--input", glazed, "--plan", tmp_path / "plan.json", "--output", tmp_path / "cli", "--json")
    # Both default to auto, and choose alike from the planned images.
    r = btfkit.reconstruct(archive, hybrid)
    assert r.interpolation == out["interpolation"] != "auto"
    assert r.save(tmp_path / "py") == 6561
    ours, theirs = btfkit.open(tmp_path / "py"), btfkit.open(tmp_path / "cli")
    for light, view in [(0, 0), (10, 20), (44, 44), (80, 3)]:
        # save() writes what the CLI writes, to the bit ...
        np.testing.assert_array_equal(ours.image(light, view), theirs.image(light, view))
        # ... and image() is the same value before the half-float rounding.
        np.testing.assert_allclose(r.image(light, view), theirs.image(light, view), rtol=2e-3, atol=1e-5)
    measured = hybrid.pairs[7]
    np.testing.assert_allclose(r.image(*measured), archive.image(*measured), rtol=1e-6, atol=1e-7)
    full = r.to_array()
    assert full.shape == (81, 81, 32, 32, 3)
    np.testing.assert_allclose(full[10, 20], r.image(10, 20), rtol=1e-5, atol=1e-6)


def test_auto_matches_cli(archive, glazed, hybrid, cli, tmp_path):
    hybrid.save(tmp_path / "plan.json")
    out = cli.run(
        "estimate", "--input", glazed, "--plan", tmp_path / "plan.json", "--interpolation", "auto", "--json"
    ).stdout.strip().splitlines()[-1]
    est = json.loads(out)
    r = btfkit.reconstruct(archive, hybrid, interpolation="auto")
    assert r.interpolation == est["interpolation"]
    assert r.auto_estimates[r.interpolation] == pytest.approx(est["estimated_rmse"], rel=1e-9)
    assert r.estimated_rmse() == pytest.approx(est["estimated_rmse"], rel=1e-9)


def test_render_and_compare_match_cli(archive, glazed, hybrid, cli, tmp_path):
    hybrid.save(tmp_path / "plan.json")
    cli.run("render", "--input", glazed, "--plan", tmp_path / "plan.json", "--size", 48, "--output", tmp_path / "sparse")
    cli.run("render", "--input", glazed, "--size", 48, "--output", tmp_path / "full")
    sparse = btfkit.render(archive, hybrid, size=48)
    full = btfkit.render(archive, size=48)
    assert list(sparse) == list(btfkit.LIGHTS)
    for light in btfkit.LIGHTS:
        # JPEG input: the CLI's PNGs are the renders at exposure 1.
        for ours, where in [(sparse, "sparse"), (full, "full")]:
            png = btfkit.read_png(tmp_path / where / f"render-{light}.png")
            assert ours[light].shape == (48, 48, 3)
            assert btfkit.compare(ours[light], png)["mse"] == 0.0
        m = btfkit.compare(sparse[light], full[light])
        want = cli.json_out(
            "compare", tmp_path / "sparse" / f"render-{light}.png", tmp_path / "full" / f"render-{light}.png", "--json"
        )
        for k in ("mse", "psnr", "delta_e76", "delta_e2000", "ssim"):
            assert m[k] == pytest.approx(want[k], rel=1e-12), k
    same = btfkit.compare(full["left"], full["left"])
    assert same["mse"] == 0.0 and same["psnr"] == float("inf") and same["ssim"] == pytest.approx(1.0)


def test_write_png_round_trip(tmp_path):
    img = np.random.default_rng(1).integers(0, 256, size=(5, 7, 3), dtype=np.uint8)
    btfkit.write_png(tmp_path / "x.png", img)
    np.testing.assert_array_equal(btfkit.read_png(tmp_path / "x.png"), img)


def test_errors_are_the_clis(cli, tmp_path, archive, hybrid):
    missing = tmp_path / "missing.zip"
    want = cli.run("info", missing, check=False).stderr.strip().splitlines()[-1]
    with pytest.raises(btfkit.BtfError) as e:
        btfkit.open(missing)
    assert want == f"error: {e.value}"
    bad = tmp_path / "bad.zip"
    bad.write_bytes(b"PK\x03\x04 not really a zip")
    want = cli.run("info", bad, check=False).stderr.strip().splitlines()[-1]
    with pytest.raises(btfkit.BtfError) as e:
        btfkit.open(bad)
    assert want == f"error: {e.value}"
    with pytest.raises(btfkit.BtfError, match="strategy \"lattice\""):
        btfkit.plan(archive, strategy="lattice")
    with pytest.raises(btfkit.BtfError, match="pair \\(light 81, view 0\\)"):
        archive.image(81, 0)
    with pytest.raises(btfkit.BtfError, match="interpolation"):
        btfkit.reconstruct(archive, hybrid, interpolation="spline")
    with pytest.raises(btfkit.BtfError, match="\\(h, w, 3\\)"):
        btfkit.compare(np.zeros((4, 4)), np.zeros((4, 4)))
    nan = np.zeros((4, 4, 3), dtype=np.float32)
    nan[1, 2, 0] = np.nan
    with pytest.raises(btfkit.BtfError, match="pixel \\(x 2, y 1\\) channel 0 is NaN"):
        btfkit.compare(nan, nan)


def test_missing_planned_image_is_named(archive, hybrid, tmp_path):
    # An EXR folder of every pair, less one planned image (named by the plan's CSV).
    btfkit.reconstruct(archive, btfkit.plan(archive, strategy="all")).save(tmp_path / "btf")
    hybrid.save(tmp_path / "plan.csv", image_ext="exr")
    rows = (tmp_path / "plan.csv").read_text().splitlines()[1:]
    index, light, view, *_, name = rows[7].split(",")
    (tmp_path / "btf" / name).unlink()
    gap = btfkit.open(tmp_path / "btf")
    assert not gap.has_pair(int(light), int(view))
    with pytest.raises(btfkit.BtfError, match=f"missing image for pair \\(light {light}, view {view}\\)"):
        btfkit.reconstruct(gap, hybrid)


def test_heavy_work_releases_the_interpreter(archive, hybrid):
    # While reconstruct().to_array() runs in Rust, another Python thread runs.
    r = btfkit.reconstruct(archive, hybrid)
    count, stop = [0], threading.Event()

    def spin():
        while not stop.is_set():
            count[0] += 1

    t = threading.Thread(target=spin)
    t.start()
    try:
        before = count[0]
        r.to_array()
        during = count[0] - before
    finally:
        stop.set()
        t.join()
    assert during > 1000, f"the other thread ran {during} steps during the reconstruction"
