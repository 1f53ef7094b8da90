"""The Ray driver on a local cluster: the outputs of `sdftrack batch`, resumable, retried."""

import json
import os
from pathlib import Path

import pytest
import ray

import sdftrack
import sdftrack.batch


@pytest.fixture(scope="module")
def cluster():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def results(d: Path):
    return sorted(p for p in d.iterdir() if p.name[0].isdigit() and p.suffix == ".json")


def timeless(p: Path):
    v = json.loads(p.read_text())
    del v["seconds"]
    return v


def test_ray_writes_the_outputs_of_sdftrack_batch(cluster, cli, mini, tmp_path):
    manifest = mini / "manifest.tsv"
    cli("batch", manifest, "-o", tmp_path / "cli", "--mesh")
    summary = sdftrack.batch.run(manifest, tmp_path / "ray", mesh=True, progress=False)
    assert (summary["tracked"], summary["already_complete"], summary["failed"]) == (3, 0, [])
    assert summary["frames"] == 60 and summary["threads"] == 2
    a, b = results(tmp_path / "cli"), results(tmp_path / "ray")
    assert [p.name for p in a] == [p.name for p in b] == ["00000-t000.json", "00001-t001.json", "00002-t002.json"]
    for x, y in zip(a, b):
        assert timeless(x) == timeless(y), x.name
        # The meshes too, byte for byte.
        assert x.with_suffix(".ply").read_bytes() == y.with_suffix(".ply").read_bytes()
    on_disk = json.loads((tmp_path / "ray" / "summary-ray.json").read_text())
    cli_summary = json.loads((tmp_path / "cli" / "summary-0-of-1.json").read_text())
    assert set(on_disk) == set(cli_summary)
    for k in ("format", "entries", "tracked", "frames", "label", "settings", "model_crc32", "mesh"):
        assert on_disk[k] == cli_summary[k], k
    # eval --results scores the Ray outputs as the command's.
    scored = [
        json.loads(cli("eval", "--results", d, "--no-shape", "--json", "-", "-o", tmp_path / f"ev_{d.name}").stdout)
        for d in (tmp_path / "cli", tmp_path / "ray")
    ]
    row = "batch results (fast)"
    for g in ("all", "easy", "medium", "hard"):
        for k in ("success", "precision", "accuracy", "robustness"):
            assert scored[0]["runs"][row][g][k] == scored[1]["runs"][row][g][k]

    # A second run resumes: everything is there.
    again = sdftrack.batch.run(manifest, tmp_path / "ray", mesh=True, progress=False)
    assert (again["tracked"], again["already_complete"]) == (0, 3)
    # Other settings into the same folder are refused before any work.
    with pytest.raises(sdftrack.BatchError, match="other settings"):
        sdftrack.batch.run(manifest, tmp_path / "ray", mesh=True, no_chamfer=True, progress=False)


def test_a_dead_worker_is_retried_and_bad_entries_are_listed(cluster, cli, mini, tmp_path):
    # Defined here, so that Ray ships it by value (the workers cannot import this file).
    def crash_once(entry, outdir, entries, settings):
        """A task whose worker dies the first time it runs entry 1 (Ray then retries it)."""
        import os
        from pathlib import Path

        import sdftrack.batch

        marker = Path(outdir) / f"crashed-{entry['index']}"
        if entry["index"] == 1 and not marker.exists():
            marker.write_text("x")
            os._exit(1)
        return sdftrack.batch.track_entry(entry, outdir, entries, settings)

    manifest = tmp_path / "m.tsv"
    logs = sorted(mini.glob("*.mcap"))
    manifest.write_text(f"{logs[2]}\n{logs[1]}\n{tmp_path / 'gone.mcap'}\n")
    out = tmp_path / "out"
    s = sdftrack.batch.run(manifest, out, progress=False, entry_fn=crash_once)
    assert (out / "crashed-1").exists(), "the worker died once"
    assert s["tracked"] == 2
    assert [f["index"] for f in s["failed"]] == [2]
    assert "gone.mcap" in s["failed"][0]["error"]
    cli("batch", manifest, "-o", tmp_path / "cli", check=False)
    assert [p.name for p in results(out)] == [p.name for p in results(tmp_path / "cli")]
    for x, y in zip(results(out), results(tmp_path / "cli")):
        assert timeless(x) == timeless(y)
    # The command line: the failed entry fails again (exit 1), the others are skipped.
    assert sdftrack.batch.main([str(manifest), "-o", str(out), "--no-progress"]) == 1
    s = json.loads((out / "summary-ray.json").read_text())
    assert (s["tracked"], s["already_complete"], len(s["failed"])) == (0, 2, 1)
