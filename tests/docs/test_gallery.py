"""The figure gallery (benchmarks/gallery.py, ``make gallery``) renders every figure the
command line writes: with the tiny budgets each command exits 0 and writes each figure of
``FIGURES``, as a readable PNG with content (not a blank or one-colour canvas)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

GALLERY = Path(__file__).resolve().parents[2] / "benchmarks" / "gallery.py"


def _gallery():
    spec = importlib.util.spec_from_file_location("gallery", GALLERY)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_figure_writing_command_has_tiny_settings_and_expected_figures():
    gallery = _gallery()
    assert set(gallery.TINY) == set(gallery.RUNS) == set(gallery.FIGURES)
    for name, argv in gallery.TINY.items():
        assert argv[0] == gallery.RUNS[name][0] == name
    assert len(gallery.expected_figures()) == sum(len(f) for f in gallery.FIGURES.values())


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_tiny_gallery_renders_every_figure(tmp_path):
    import matplotlib.image as mpimg

    gallery = _gallery()
    records = gallery.run_all(tmp_path, list(gallery.TINY), timeout=600, tiny=True,
                              in_process=True)
    for r in records:
        assert r["returncode"] == 0, (r["name"], r["stderr_tail"])
        assert not r["missing"], (r["name"], r["missing"])
    for name in gallery.expected_figures():
        path = tmp_path / name
        assert path.is_file() and path.stat().st_size > 0, name
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        img = np.asarray(mpimg.imread(path))[..., :3]  # RGB in [0, 1]
        assert img.ndim == 3 and min(img.shape[:2]) >= 100, (name, img.shape)
        assert float(img.var()) > 0, f"{name} is one colour"
        # something is drawn: more than 1 % of the pixels are not the white background,
        # in more than a handful of colours (lines, markers, text, colour maps)
        ink = np.any(img < 0.95, axis=-1)
        assert ink.mean() > 0.01, f"{name}: {ink.mean():.2%} of the pixels drawn"
        colours = np.unique((img[ink] * 255).astype(np.uint8), axis=0)
        assert len(colours) > 8, f"{name}: {len(colours)} colours"
    index = gallery.write_index(tmp_path, records).read_text()
    assert all(name in index for name in gallery.expected_figures())
