"""``fovcam runs frames``: a run's camera frames written byte for byte, names sorted by time, --every."""

from pathlib import Path

from controller.cli import main as fovcam
from controller.runtime.recording import Recorder


def _run(d: Path) -> list[bytes]:
    rec = Recorder(d, run_id="cam")
    jpegs = [b"\xff\xd8frame%03d\xff\xd9" % k for k in range(12)]
    for k, j in enumerate(jpegs):
        rec.image(0.25 * k + 1.5, j, 80, 60)
        rec.write("/fov_metrics", 0.25 * k + 1.5, {"t": 0.25 * k, "in_fov": True, "angle_to_axis_deg": 0.1})
    rec.finish()
    return jpegs


def test_frames_all_and_every(tmp_path, capsys):
    jpegs = _run(tmp_path)
    assert fovcam(["runs", "--dir", str(tmp_path), "frames", "cam"]) == 0
    out = tmp_path / "frames" / "cam"  # the default: where the console's Label page looks
    files = sorted(out.iterdir())
    assert [f.name for f in files][:3] == ["t000001.500000.jpg", "t000001.750000.jpg", "t000002.000000.jpg"]
    assert [f.read_bytes() for f in files] == jpegs and "wrote 12 frames" in capsys.readouterr().out
    assert fovcam(["runs", "frames", str(tmp_path / "cam.mcap"), "--out", str(tmp_path / "e3"), "--every", "3"]) == 0
    assert [f.read_bytes() for f in sorted((tmp_path / "e3").iterdir())] == jpegs[::3]


def test_frames_bad_input(tmp_path, capsys):
    _run(tmp_path)
    assert fovcam(["runs", "--dir", str(tmp_path), "frames", "cam", "--every", "0"]) == 2
    assert capsys.readouterr().err.strip() == "fovcam runs frames: --every must be >= 1, got 0"
    assert fovcam(["runs", "--dir", str(tmp_path), "frames", "nope"]) == 2
    assert "fovcam runs frames: run 'nope' not found" in capsys.readouterr().err
    rec = Recorder(tmp_path, run_id="headless")
    rec.write("/fov_metrics", 0.0, {"t": 0.0, "in_fov": True, "angle_to_axis_deg": 0.1})
    rec.finish()
    assert fovcam(["runs", "--dir", str(tmp_path), "frames", "headless"]) == 2
    assert "has no JPEG/PNG camera frames" in capsys.readouterr().err
    assert not (tmp_path / "frames" / "headless").exists()
