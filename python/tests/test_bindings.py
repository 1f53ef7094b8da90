"""The bindings against the sdftrack command: the same bits, the same messages."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

import sdftrack


def track_json(cli, log: Path, tmp: Path, *extra):
    """`sdftrack track LOG --json` lines, and the output log's path."""
    out = tmp / f"{log.stem}.out.mcap"
    frames = tmp / f"{log.stem}.json"
    cli("track", log, "-o", out, "--json", frames, *extra)
    return [json.loads(l) for l in frames.read_text().splitlines()], out


def track_py(log: Path, tracker: "sdftrack.Tracker"):
    results, times = [], []
    for scan in sdftrack.read_log(log):
        if scan.index == 0:
            r = tracker.init(scan.points, scan.boxes["target"])
        else:
            r = tracker.step(scan.points)
        results.append(r)
        times.append(scan.time_ns)
    return results, times


def as_f32(x) -> np.float32:
    # The JSON holds the tracker's f32 widened to f64: exact both ways.
    return np.float32(x)


def test_step_gives_the_bits_of_track_json(cli, mini, tmp_path):
    for log in sorted(mini.glob("*.mcap")):
        lines, _ = track_json(cli, log, tmp_path)
        results, times = track_py(log, sdftrack.Tracker())
        assert len(results) == len(lines) == 20
        for r, t, line in zip(results, times, lines):
            # The very line the command writes ...
            assert json.loads(r.json("target", t)) == line
            # ... and the values behind it, bit for bit.
            p = line["pose"]
            assert r.pose == tuple(float(as_f32(p[k])) for k in ("x", "y", "z", "yaw"))
            s = line["size"]
            assert r.box[4:] == tuple(float(as_f32(s[k])) for k in ("l", "w", "h"))
            assert r.sdf_loss == float(as_f32(line["sdf_loss"]))
            assert (r.health, r.points_used, r.iterations) == (line["health"], line["points_used"], line["iterations"])


def test_the_json_lines_are_the_commands_text(cli, mini, tmp_path):
    log = sorted(mini.glob("*.mcap"))[2]
    _, out = track_json(cli, log, tmp_path)
    text = (tmp_path / f"{log.stem}.json").read_text().splitlines()
    results, times = track_py(log, sdftrack.Tracker())
    assert [r.json("target", t) for r, t in zip(results, times)] == text


def test_shape_mesh_is_the_mesh_of_the_output_log(cli, mini, tmp_path):
    from mcap.reader import make_reader

    log = sorted(mini.glob("*.mcap"))[0]
    _, out = track_json(cli, log, tmp_path)
    with open(out, "rb") as f:
        shapes = [m for _, _, m in make_reader(f).iter_messages(topics=["/sdftrack/shape"])]
    last = json.loads(shapes[-1].data)["entities"][0]["triangles"][0]
    tracker = sdftrack.Tracker()
    track_py(log, tracker)
    v, f = tracker.shape_mesh(resolution=20)
    assert v.dtype == np.float32 and v.shape[1] == 3 and f.dtype == np.uint32
    assert f.ravel().tolist() == last["indices"]
    logged = np.array([[p["x"], p["y"], p["z"]] for p in last["points"]])
    # The log rounds mesh coordinates to 0.1 mm.
    assert logged.shape == v.shape
    assert np.abs(logged - v.astype(np.float64)).max() <= 0.5e-4 + 1e-9
    # mesh_code meshes any code the same way.
    v2, f2 = sdftrack.mesh_code(tracker.code, tracker.size, resolution=20)
    assert np.array_equal(v, v2) and np.array_equal(f, f2)


def test_an_int8_model_gives_the_bits_of_track_with_that_model(cli, mini, tmp_path):
    q_cli = tmp_path / "q.sdfm"
    cli("quantize", "-o", q_cli)
    blob = sdftrack.quantize()
    assert blob == q_cli.read_bytes()
    q_py = tmp_path / "q_py.sdfm"
    assert sdftrack.quantize(out=q_py) == blob and q_py.read_bytes() == blob
    log = sorted(mini.glob("*.mcap"))[2]
    lines, _ = track_json(cli, log, tmp_path, "--model", q_cli)
    for model in (blob, q_cli, str(q_cli)):
        tracker = sdftrack.Tracker(model=model)
        assert tracker.model_format == "int8"
        results, times = track_py(log, tracker)
        assert [json.loads(r.json("target", t)) for r, t in zip(results, times)] == lines


def test_the_device_model_gives_the_bits_of_track_with_it(cli, mini, tmp_path):
    # The narrower int8 model the microcontroller image runs (core/models/README.md).
    device = Path(__file__).resolve().parents[2] / "core" / "models" / "device_int8.sdfm"
    log = sorted(mini.glob("*.mcap"))[1]
    (tmp_path / "device").mkdir()
    (tmp_path / "default").mkdir()
    lines, _ = track_json(cli, log, tmp_path / "device", "--model", device, "--preset", "embedded")
    default, _ = track_json(cli, log, tmp_path / "default", "--preset", "embedded")
    assert lines != default
    tracker = sdftrack.Tracker(model=device, preset="embedded")
    assert tracker.model_format == "int8"
    results, times = track_py(log, tracker)
    assert [json.loads(r.json("target", t)) for r, t in zip(results, times)] == lines


def test_points_in_any_layout_give_the_same_result(mini):
    log = sdftrack.read_log(sorted(mini.glob("*.mcap"))[1])
    s0, s1 = log[0], log[1]
    box = s0.boxes["target"]

    def first_two(convert):
        t = sdftrack.Tracker()
        t.init(convert(s0.points), box)
        return t.step(convert(s1.points)).json()

    want = first_two(lambda p: p)
    wide = lambda p: np.hstack([p, np.ones((len(p), 1), np.float32)])[:, :3]  # a strided view
    assert first_two(wide) == want
    assert first_two(lambda p: p.astype(np.float64)) == want
    assert first_two(lambda p: np.asfortranarray(p)) == want
    assert first_two(lambda p: p.tolist()) == want
    t = sdftrack.Tracker()
    with pytest.raises(ValueError, match=r"points\[:, :3\]"):
        t.init(np.zeros((5, 4), np.float32), box)
    with pytest.raises(ValueError, match="N x 3"):
        t.init(np.zeros(6, np.float32), box)


def cli_error(cli, *args) -> str:
    r = cli(*args, check=False)
    assert r.returncode == 1, r.stderr
    prefix = "sdftrack: error: "
    assert r.stderr.startswith(prefix), r.stderr
    return r.stderr[len(prefix):].strip()


def test_errors_carry_the_commands_messages(cli, mini, tmp_path):
    good = sorted(mini.glob("*.mcap"))[0]
    out = tmp_path / "o.mcap"
    for name, data in [("garbage.mcap", b"not a log at all"), ("cut.mcap", good.read_bytes()[:5000])]:
        bad = tmp_path / name
        bad.write_bytes(data)
        said = cli_error(cli, "track", bad, "-o", out)
        with pytest.raises(sdftrack.LogError) as e:
            sdftrack.read_log(bad)
        assert str(e.value) == said
        assert isinstance(e.value, sdftrack.SdftrackError)
    missing = tmp_path / "missing.mcap"
    with pytest.raises(sdftrack.LogError) as e:
        sdftrack.read_log(missing)
    assert str(e.value) == cli_error(cli, "track", missing, "-o", out)

    model = tmp_path / "bad.sdfm"
    model.write_bytes(b"SDFM" + bytes(100))
    said = cli_error(cli, "track", good, "-o", out, "--model", model)
    with pytest.raises(sdftrack.ModelError) as e:
        sdftrack.Tracker(model=model)
    assert str(e.value) == said
    with pytest.raises(sdftrack.ModelError, match="model bytes"):
        sdftrack.Tracker(model=b"SDFM" + bytes(100))
    assert not out.exists()

    t = sdftrack.Tracker()
    with pytest.raises(sdftrack.TrackError, match="step before init"):
        t.step(np.zeros((3, 3), np.float32))
    with pytest.raises(sdftrack.TrackError, match="length is 0"):
        t.init(np.zeros((3, 3), np.float32), (1, 2, 0, 0, 0.0, 1.8, 1.5))
    with pytest.raises(ValueError, match="7 values"):
        t.init(np.zeros((3, 3), np.float32), (1, 2, 3))
    with pytest.raises(ValueError, match="preset"):
        sdftrack.Tracker(preset="slow")
    with pytest.raises(sdftrack.OutputError, match="is a directory"):
        sdftrack.quantize(out=tmp_path)


def test_read_log_gives_the_scans_and_boxes(cli, mini, tmp_path):
    path = sorted(mini.glob("*.mcap"))[0]
    lines, _ = track_json(cli, path, tmp_path)
    log = sdftrack.read_log(path)
    assert len(log) == len(lines)
    scans = list(log)
    assert [s.time_ns for s in scans] == [l["time_ns"] for l in lines]
    assert scans[0].points.dtype == np.float32 and scans[0].points.shape[1] == 3
    assert "target" in scans[0].boxes and len(scans[0].boxes) > 1
    only = sdftrack.read_log(path, track_id="target")
    assert set(only[0].boxes) == {"target"}
    assert only[0].boxes["target"] == scans[0].boxes["target"]
    assert "sdftrack.sim" in log.metadata
    assert log.true_surface is not None and log.true_surface.shape[1] == 3
    assert log[-1].index == len(log) - 1
    with pytest.raises(IndexError):
        log[len(log)]
    # Iterating again starts over.
    assert len(list(log)) == len(log)


def test_metrics_give_the_reference_values_of_docs_metrics():
    gt = (10.0, 2.0, -0.8, 0.3, 4.2, 1.8, 1.5)
    moved = lambda **d: tuple(gt[i] + d.get(k, 0.0) for i, k in enumerate("x y z yaw l w h".split()))
    assert sdftrack.iou_3d(gt, moved(x=0.5)) == pytest.approx(0.685654, abs=1e-6)
    assert sdftrack.iou_3d(gt, moved(yaw=math.radians(10))) == pytest.approx(0.806269, abs=1e-6)
    assert sdftrack.iou_3d(gt, moved(z=0.3)) == pytest.approx(0.666667, abs=1e-6)
    assert sdftrack.iou_3d(gt, moved(z=0.3, h=-0.3)) == pytest.approx(0.636364, abs=1e-6)
    assert sdftrack.iou_3d(gt, moved(x=20.0)) == 0.0
    assert sdftrack.center_distance(gt, moved(x=0.5)) == pytest.approx(0.5, abs=1e-6)
    assert sdftrack.success([1, 0.9, 0.75, 0.5, 0.2, 0]) == pytest.approx(57.916667, abs=1e-6)
    ious = [0.91, 0.77, 0.62, 0.43, 0.81, 0.0, 0.56]
    assert sdftrack.success(ious) == pytest.approx(59.642857, abs=1e-6)
    assert sdftrack.precision([0, 0.05, 0.15, 0.4, 1.1, 3.0]) == pytest.approx(70.0, abs=1e-6)
    assert sdftrack.precision([0.05, 0.12, 0.33, 0.87, 0.14, 2.50, 0.47]) == pytest.approx(71.428571, abs=1e-6)
    assert sdftrack.robustness(ious) == pytest.approx(0.6, abs=1e-6)
    assert sdftrack.accuracy(ious) == pytest.approx(0.585714, abs=1e-6)
    m = sdftrack.Metrics()
    for t in ([0.93, 0.82, 0.71], [0.52, 0.22, 0.61, 0.66, 0.12]):
        for iou in t:
            m.push(iou, 0.1)
        m.end_tracklet()
    assert m.robustness == pytest.approx(0.61875, abs=1e-6)
    assert (m.frames, m.tracklets) == (8, 2)
    assert m.push_boxes(gt, moved(x=0.5)) == pytest.approx((0.685654, 0.5), abs=1e-6)
