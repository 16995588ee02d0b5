"""The H1 a Welch estimate expects from a model: the window's resolution bias, modelled.

Part of :mod:`model.identify` (its docstring states the conventions).

A Welch estimate does not measure ``H(f_k)`` at its bins but the ratio of
window-smoothed spectra (Schmidt, "Resolution bias errors in spectral density,
frequency response and coherence function measurements", *J. Sound Vib.* 101,
1985; Bendat & Piersol, *Random Data*, 4th ed., 2010, sec. 8.5, 9.1):

``E[S_xx](f_k) = int K(f_k - v) S_xx(v) dv``,
``E[S_xy](f_k) = int K(f_k - v) S_xx(v) H(v) dv``,
``E[H1](f_k) = E[S_xx]^-1 E[S_xy]``,

``K = |W|^2`` the data window's spectral kernel (Hann: main lobe +-2 bins).
With a lightly damped resonance only a few bins wide (a record too short
for the resolution the damping wants) ``E[H1]`` is flatter and wider than
``H``: a fit of ``H`` itself overestimates the damping and, where ``S_xx``
slopes across the resonance (a hunting line near a car-body mode), shifts
the frequency. The fits compare the measured H1 with this expectation, the
model evaluated on a grid of :data:`SUBBINS` points per bin over
:data:`REACH_BINS` bins about each bin, ``S_xx`` interpolated linearly from
the estimate's own input spectra.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import lru_cache

import numpy as np

from ..spectral import window
from .estimate import FrfEstimate

#: Model evaluations per bin of the estimate.
SUBBINS = 4
#: Half-width of the kernel used, bins (Hann's main lobe is +-2 bins; side lobes < 1e-3).
REACH_BINS = 3


@lru_cache(maxsize=4)
def window_kernel(subbins: int = SUBBINS, reach: int = REACH_BINS) -> np.ndarray:
    """``|W(delta)|^2`` of the Hann window at ``delta = -reach .. reach`` bins in ``1/subbins`` steps, sum 1."""
    n = 1024
    w = window(n)
    delta = np.arange(-reach * subbins, reach * subbins + 1) / subbins
    dft = np.exp(-2j * np.pi * np.outer(delta, np.arange(n)) / n) @ w
    k = np.abs(dft) ** 2
    return k / k.sum()


def _interp_complex(f: np.ndarray, fp: np.ndarray, yp: np.ndarray) -> np.ndarray:
    """Linear interpolation of complex ``yp (nf, ...)`` at ``f`` (held at the ends)."""
    flat = yp.reshape(yp.shape[0], -1)
    out = np.empty((f.size, flat.shape[1]), complex)
    for j in range(flat.shape[1]):
        out[:, j] = np.interp(f, fp, flat[:, j].real) + 1j * np.interp(f, fp, flat[:, j].imag)
    return out.reshape(f.size, *yp.shape[1:])


def window_smoothers(
    fulls: Sequence[FrfEstimate], selections: Sequence[FrfEstimate]
) -> tuple[np.ndarray, list[Callable[[np.ndarray], np.ndarray]]]:
    """One fine frequency grid and, per estimate, the map from the model on it to ``E[H1]``.

    Parameters
    ----------
    fulls : sequence of FrfEstimate
        The whole estimates (their input spectra ``s_in`` are interpolated); one bin width.
    selections : sequence of FrfEstimate
        The bins fitted of each (selections of ``fulls``).

    Returns
    -------
    fine_hz : numpy.ndarray
        ``(n_fine,)`` Hz: evaluate the model here.
    smooth : list of callable
        ``smooth[i](h_fine (n_fine, q)) -> (nf_i, q)``: ``E[H1]`` at selection ``i``'s bins.
    """
    kernel = window_kernel()
    reach = (kernel.size - 1) // 2
    bw = selections[0].bin_width_hz
    b_all = np.concatenate([sel.bin_index for sel in selections])
    lo = int(b_all.min()) * SUBBINS - reach
    n_fine = (int(b_all.max()) - int(b_all.min())) * SUBBINS + 2 * reach + 1
    fine_hz = (lo + np.arange(n_fine)) / SUBBINS * bw
    smooth = [
        _smoother(kernel, fine_hz, lo, f, sel) for f, sel in zip(fulls, selections, strict=True)
    ]
    return fine_hz, smooth


def _smoother(
    kernel: np.ndarray, fine_hz: np.ndarray, lo: int, full: FrfEstimate, sel: FrfEstimate
) -> Callable[[np.ndarray], np.ndarray]:
    reach = (kernel.size - 1) // 2
    s_fine = _interp_complex(fine_hz, full.freqs_hz, full.s_in)  # (n_fine, q, q)
    idx = (sel.bin_index * SUBBINS - lo)[:, None] + np.arange(-reach, reach + 1)[None, :]
    den = np.einsum("k,fkab->fab", kernel, s_fine[idx])

    def smooth(h_fine: np.ndarray) -> np.ndarray:
        sh = np.einsum("nab,nb->na", s_fine, h_fine)
        num = np.einsum("k,fka->fa", kernel, sh[idx])
        return np.linalg.solve(den, num[..., None])[..., 0]

    return smooth
