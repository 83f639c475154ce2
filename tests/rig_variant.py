"""``rigs/paper.toml`` with some keys changed, for tests that need a rig of another camera or work area."""

from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "rigs" / "paper.toml"
_ABSOLUTE = (('"robots/', f'"{REPO}/rigs/robots/'), ('"cameras/', f'"{REPO}/rigs/cameras/'),
             ('"../controller/', f'"{REPO}/controller/'))


def paper_rig_variant(path: Path, *replacements: tuple[str, str]) -> Path:
    """Write ``rigs/paper.toml`` to ``path`` with each ``(old, new)`` of ``replacements`` applied to its first
    occurrence (each must occur) and the files it names made absolute; returns ``path``."""
    text = PAPER.read_text()
    for old, new in replacements:
        assert old in text, old
        text = text.replace(old, new, 1)
    for old, new in _ABSOLUTE:
        text = text.replace(old, new)
    path.write_text(text)
    return path
