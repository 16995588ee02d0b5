"""The pieces of the honest intervals against closed forms: window kernel, E[H1], reference estimate."""

from __future__ import annotations

import numpy as np
from fit_synth import apply_response, broadband

from model.identify import base_transmissibility, reference_frf, welch_frf
from model.identify.leakage import SUBBINS, window_kernel, window_smoothers

FS = 100.0


def test_hann_kernel_has_the_closed_form_main_lobe():
    k = window_kernel()
    c = (k.size - 1) // 2
    assert abs(k.sum() - 1) < 1e-12 and np.allclose(k, k[::-1])
    # Hann DFT: W(0) = N/2, W(+-1) = -N/4, W(+-2) = 0
    assert abs(k[c + SUBBINS] / k[c] - 0.25) < 1e-6
    assert k[c + 2 * SUBBINS] / k[c] < 1e-9


def test_expected_h1_of_a_flat_response_is_the_response():
    rng = np.random.default_rng(5)
    x = broadband(20000, rng, FS)
    est = welch_frf([x], 2.0 * x, FS, 0.2, (1.0, 10.0))
    fine, (smooth,) = window_smoothers([est], [est])
    h = np.full((fine.size, 1), 2.0 - 0.5j)
    assert np.allclose(smooth(h), 2.0 - 0.5j, rtol=1e-12)


def test_reference_estimate_is_free_of_the_input_noise_bias_of_h1():
    """Car-body noise as strong as its motion halves H1; the frame-referenced estimate is unbiased."""
    rng = np.random.default_rng(11)
    n = 200_000
    frame = broadband(n, rng, FS)
    body = apply_response(frame, lambda f: 1.0 / (1.0 + 0.05j * f), FS)  # any linear path
    eq = apply_response(body, lambda f: base_transmissibility(f, 6.0, 0.1), FS)
    x = body + np.std(body) * rng.normal(size=n)  # input SNR 1 (white, 0-50 Hz)
    y = eq + 0.05 * np.std(eq) * rng.normal(size=n)
    band = (2.0, 10.0)
    h1 = welch_frf([x], y, FS, 0.25, band)
    ref = reference_frf([frame + 0.05 * rng.normal(size=n)], x, y, FS, 0.25, band)
    truth = base_transmissibility(h1.freqs_hz, 6.0, 0.1)
    # H1 = H S_xx / (S_xx + S_nn): well below the truth where the body's PSD is under the noise's
    assert np.median(np.abs(h1.h[:, 0]) / np.abs(truth)) < 0.8
    ratio = np.abs(ref.h[:, 0]) / np.abs(truth)
    assert abs(np.median(ratio) - 1) < 0.03
    # and its stated variance is about the scatter: 95 % of bins within 2.5 sigma
    z = np.abs(ref.h[:, 0] - truth) / np.sqrt(ref.cov[:, 0, 0].real)
    assert np.mean(z < 2.5) > 0.9
