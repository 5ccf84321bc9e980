"""Looking at clips: a contact sheet and an animated GIF of a shipped clip, through the command line."""

from __future__ import annotations

import numpy as np
from PIL import Image

from tests.training.motions.conftest import LIBRARY
from training.motions.__main__ import main


def test_render_command_writes_a_sheet_and_a_video(tmp_path):
    sheet, video = tmp_path / "s.png", tmp_path / "v.gif"
    assert (
        main(["render", str(LIBRARY / "backhand_push_08.npz"), "--sheet", str(sheet), "--video", str(video)])
        == 0
    )
    img = np.asarray(Image.open(sheet).convert("RGB"))
    # Two camera rows of 300 px under a title strip, eight phase frames of 320 px across.
    assert img.shape[0] > 600 and img.shape[1] == 8 * 320
    tiles = [img[22:322, k * 320 : (k + 1) * 320] for k in range(8)]
    assert all(t.std() > 10 for t in tiles)  # something drawn, not a blank frame
    assert np.abs(tiles[0].astype(int) - tiles[4].astype(int)).mean() > 1  # the body moved
    gif = Image.open(video)
    assert gif.n_frames >= 25  # about a second at 30 frames per second


def test_check_command_passes_shipped_clips(capsys):
    assert main(["check", str(LIBRARY / "forehand_smash_00.npz"), str(LIBRARY / "crossover_left.npz")]) == 0
    assert capsys.readouterr().out.count(": ok") == 2
