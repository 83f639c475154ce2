"""OpenCV's own calibration images, from the Debian package opencv-doc (CI installs it: .ci/run)."""

import subprocess
from pathlib import Path

LEFT = [f"left{i:02d}.jpg" for i in range(1, 15) if i != 10]  # OpenCV ships no left10.jpg


def opencv_doc_left_images() -> list[Path]:
    """OpenCV's left01–14.jpg (9×6 inner corners, 640×480), where dpkg installed opencv-doc's files."""
    try:
        listing = subprocess.run(["dpkg", "-L", "opencv-doc"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError) as e:
        raise AssertionError("the Debian package opencv-doc is needed (apt-get install -y opencv-doc)") from e
    found = {Path(p).name: Path(p) for p in listing.splitlines() if "/examples/data/left" in p}
    missing = [n for n in LEFT if n not in found]
    assert not missing, f"opencv-doc lacks {missing}"
    return [found[n] for n in LEFT]


def link_images(paths, folder: Path) -> Path:
    """Symbolic links to ``paths`` in ``folder`` (created); returns the folder."""
    folder.mkdir(parents=True, exist_ok=True)
    for p in paths:
        (folder / p.name).symlink_to(p)
    return folder
