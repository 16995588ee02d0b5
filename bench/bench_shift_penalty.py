"""The node shift's variance inflation where the model is exact (identification §3).

Run as ``python bench/bench_shift_penalty.py``. Synthetic records of the
mount-line form with the node where the model has it (no shift: the box and
sensor of ``tests/fit/fit_synth.py: near_node_lines``, viscous mounts at
6.5 Hz and 0.08, seeded noise), 120 and 300 s, four seeds each. Per record it
prints the shifted form's fitted shift and variance inflation (its penalty in
the forms' weights, at the final fit's resolution) and the shifted form's
weight in the average, in process. With Akaike's count of one, a shift that
explains nothing would keep about 0.27 of the weight; the inflation of 1-20
these records show is the band jackknife's leverage (the shift's information
sits in one or two bands), the caveat identification §3 states.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests" / "fit")]

from fit_synth import FS, mount_record, near_node_lines  # noqa: E402

from model.identify import fit_transmissibility, identify_suspension, welch_frf  # noqa: E402
from model.identify.mounts import MountForm  # noqa: E402

BAND_HZ = (0.5, 15.0)


def main() -> int:
    *_, shifted = near_node_lines()
    form = MountForm(
        mean_ratio=lambda f: shifted(f)(0.0)[0],
        diff_ratio=lambda f: shifted(f)(0.0)[1],
        arm_m=0.1,
        rotation_ratio=1.5,
        shifted=shifted,
    )
    truth = form.response

    def h(f: np.ndarray) -> np.ndarray:
        return truth(np.where(f > 0, f, 1e-6))(6.5, 0.08, 0.0)

    print("duration_s  seed  shift_m  inflation  shifted_weight")
    for duration in (120.0, 300.0):
        for seed in (5, 6, 7, 8):
            x, y = mount_record(h, seed=seed, duration_s=duration)
            fit = identify_suspension(x, y, FS, BAND_HZ, form=form, laws=("viscous",))
            est = welch_frf([x], y, FS, fit.bin_width_hz, BAND_HZ)
            alone = fit_transmissibility(est, None, None, True, form.with_law("viscous"))
            w = fit.form_weights.get("mount_lines_shifted", 0.0)
            print(
                f"{duration:10.0f}  {seed:4d}  {alone.nuisance[0]:+7.3f}"
                f"  {alone.nuisance_penalty:9.2f}  {w:14.3f}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
