"""docs/results/reach_strokes.png: the pushes' reaching variations beside their usual ones, at the contact
frame, from the sheet camera behind the player (training.motions.render). `python tools/reach_strokes.py`."""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.image as mpimg  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402

from sim_backend.skill.motion_clip import load_clip  # noqa: E402
from sim_backend.wbc.stance import FEASIBLE_MOTIONS  # noqa: E402
from training.motions.render import write_contact_sheet  # noqa: E402

# Nominal height, slow tempo: the reaching variations _04 (-0.22 m) and _06 (+0.22 m), the usual _08 and _12
# (-0.07 / +0.07 m) of the template's contact (+ toward the player's left).
COLUMNS = (("reach_04", "reaching, -0.22 m"), ("08", "usual, -0.07 m"), ("12", "usual, +0.07 m"),
           ("reach_06", "reaching, +0.22 m"))  # fmt: skip
PANELS = 9  # write_contact_sheet's frames across (n=8 plus the contact)


def main() -> int:
    fig, ax = plt.subplots(2, 4, figsize=(13, 8.2))
    with tempfile.TemporaryDirectory() as tmp:
        for r, skill in enumerate(("forehand_push", "backhand_push")):
            for c, (suffix, label) in enumerate(COLUMNS):
                name = f"{skill}_{suffix}"
                clip = load_clip(FEASIBLE_MOTIONS / f"{name}.npz")
                sheet = mpimg.imread(write_contact_sheet(clip, Path(tmp) / f"{name}.png", cameras=("front",)))
                w = sheet.shape[1] // PANELS
                ax[r, c].imshow(sheet[16:, 4 * w : 5 * w])  # the contact frame's panel
                ax[r, c].set_axis_off()
                ax[r, c].set_title(f"{skill.replace('_', ' ')}: {label}\n({name})", fontsize=9)
    fig.suptitle("Reaching variations at the contact frame (feasible library, from behind the player): the feet "
                 "stay, the contact moves 0.22 m\nbeyond the usual variations' (offsets of the template's contact, "
                 "+ toward the player's left)", fontsize=10)  # fmt: skip
    fig.tight_layout(h_pad=2.5)
    out = ROOT / "docs" / "results" / "reach_strokes.png"
    fig.savefig(out, dpi=110)
    print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
