"""Where on the arena floor a call came from: frequency-domain SRP-PHAT over a grid of the floor, with the
position's uncertainty.

SRP-PHAT (steered response power with the phase transform; DiBiase, Silverman & Brandstein 2001, in
"Microphone Arrays", Springer, ch. 8): the response at a candidate point is the sum over microphone pairs of the
PHAT-weighted generalised cross-correlation at the pair's time difference of arrival from that point. Computed
here in the frequency domain once per pair (the band's cross-spectra, whitened, then one inverse FFT zero-padded
`interpolation` times for sub-sample lags), then looked up for every grid point through a precomputed table of
lags: the grid costs a gather, not an FFT per point. A coarse grid over the whole floor (2 cm) on the GCCs'
envelopes (robust to small errors in the array's geometry: see `locate`), then the GCCs themselves on a 1 cm
grid within `search_radius_m` of its peak and a 2.5 mm one around the best.

Uncertainty: at the peak, each pair's measured delay (its GCC peak nearest to the predicted one, sub-sample by a
parabola) is compared with the predicted delay; the spread of these residuals (robust: median absolute
deviation) gives the delay noise sigma, and the least-squares covariance sigma^2 (J^T J)^-1, with J the
derivatives of the pairs' delays with respect to (x, y), inflated by pairs / (mics - 1) because the pairs' delays
are not independent (only mics - 1 of them are). A floor of the fine grid's quantisation is added, and
`model_error_m`: the errors the delays' spread cannot show, common to every pair (the array surveyed to ~1 cm,
the caller's head 3-7 cm up where the plane is assumed at 5 cm, the air's temperature and so the speed of sound
off by a few degrees): without it a call localised 3 cm off in a reverberant arena is declared 10 sigma away.

`pyroomacoustics_srp_phat` runs pyroomacoustics' SRP implementation on the same grid as a peer.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.fft

from poulbot.arena import Arena
from poulbot.audio.calls import SPEED_OF_SOUND_MPS


@dataclass
class Localisation:
    position_m: np.ndarray          # (3,) on the source plane; NaN if not localised
    covariance_m2: np.ndarray       # (2, 2) of (x, y)
    coherence: float                # peak response / the response of a perfectly coherent source (0..1)
    delay_sigma_s: float

    @property
    def localised(self) -> bool:
        return bool(np.all(np.isfinite(self.position_m)))


class SrpPhatLocaliser:
    def __init__(self, microphone_positions_m: np.ndarray, sample_rate_hz: int = 48000,
                 band_hz: tuple[float, float] = (2500.0, 5000.0), arena: Arena | None = None,
                 source_height_m: float = 0.05, grid_step_m: float = 0.02, fine_step_m: float = 0.0025,
                 speed_of_sound_mps: float = SPEED_OF_SOUND_MPS, interpolation: int = 2,
                 max_samples: int = 8192, min_coherence: float = 0.05, search_radius_m: float = 0.07,
                 model_error_m: float = 0.015, phat_beta: float = 0.7):
        self.mics = np.asarray(microphone_positions_m, float).reshape(-1, 3)
        if len(self.mics) < 3:
            raise ValueError("localisation on the floor needs at least 3 microphones")
        self.fs, self.band, self.c = int(sample_rate_hz), band_hz, float(speed_of_sound_mps)
        self.arena = arena or Arena()
        self.z = float(source_height_m)
        self.step, self.fine_step = float(grid_step_m), float(fine_step_m)
        self.interp, self.max_samples, self.min_coherence = int(interpolation), int(max_samples), min_coherence
        self.search_radius_m = float(search_radius_m)
        self.model_error_m = float(model_error_m)
        if not 0.0 <= phat_beta <= 1.0:
            raise ValueError(f"phat_beta {phat_beta}: must be in [0, 1] (1 = the plain phase transform)")
        self.phat_beta = float(phat_beta)
        m = len(self.mics)
        self.pairs = np.array([(i, j) for i in range(m) for j in range(i + 1, m)])
        axis = np.arange(0.0, self.arena.size_m + 1e-9, self.step)
        gx, gy = np.meshgrid(axis, axis, indexing="ij")
        self.grid = np.column_stack([gx.ravel(), gy.ravel()])
        self._lag_tables: dict[int, np.ndarray] = {}

    # -- geometry
    def delays_s(self, points_xy: np.ndarray) -> np.ndarray:
        """(G, P) time difference of arrival tau_i - tau_j of every pair for sources at the points."""
        points = np.column_stack([points_xy, np.full(len(points_xy), self.z)])
        tau = np.linalg.norm(points[:, None, :] - self.mics[None], axis=2) / self.c   # (G, M)
        return tau[:, self.pairs[:, 0]] - tau[:, self.pairs[:, 1]]

    def _lag_table(self, length: int) -> np.ndarray:
        table = self._lag_tables.get(length)
        if table is None:
            lags = np.rint(self.delays_s(self.grid) * self.fs * self.interp).astype(np.int64) % length
            table = self._lag_tables[length] = (lags.T + (np.arange(len(self.pairs)) * length)[:, None])
        return table          # (P, G) indices into the flattened (P, length) correlations

    # -- the estimate
    def correlations(self, samples: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """PHAT-weighted GCC of every pair and its envelope, each (P, n_fft * interpolation) with lag 0 first,
        and n_fft. The envelope is the magnitude of the analytic GCC (the inverse FFT of the positive
        frequencies only); the GCC is its real part."""
        x = np.asarray(samples, np.float64)
        if x.ndim != 2 or x.shape[1] != len(self.mics):
            raise ValueError(f"expected (n, {len(self.mics)}) samples, got {x.shape}")
        if len(x) > self.max_samples:   # the loudest stretch of a long call is enough
            energy = np.convolve(np.sum(x * x, axis=1), np.ones(1024), "same")
            centre = int(np.clip(np.argmax(energy), self.max_samples // 2, len(x) - self.max_samples // 2))
            x = x[centre - self.max_samples // 2:centre + self.max_samples // 2]
        n_fft = 1 << int(np.ceil(np.log2(len(x) + int(self.arena.size_m * 1.5 / self.c * self.fs))))
        spectra = np.fft.rfft(x * np.hanning(len(x))[:, None], n_fft, axis=0)          # (F, M)
        freqs = np.fft.rfftfreq(n_fft, 1.0 / self.fs)
        band = (freqs >= self.band[0]) & (freqs <= self.band[1])
        cross = spectra[band][:, self.pairs[:, 0]] * np.conj(spectra[band][:, self.pairs[:, 1]])   # (B, P)
        # PHAT-beta (Donohue, Hannemann & Dietz 2007, Signal Processing 87:1677): whitening all but a little of
        # the magnitude, so that the bins the call fills outweigh those only noise fills (a robot's motor whine,
        # a fan) while reverberation is still whitened; weights of mean 1 per pair keep a coherent source at 1.
        magnitude = np.maximum(np.abs(cross), 1e-20)
        weight = magnitude ** (1.0 - self.phat_beta)
        cross *= weight / np.maximum(weight.mean(axis=0, keepdims=True), 1e-30) / magnitude
        length = n_fft * self.interp
        full = np.zeros((len(self.pairs), length), np.complex64)    # single precision: twice as fast, enough
        full[:, np.flatnonzero(band)] = cross.T * (length / band.sum())   # 1 = a fully coherent pair's peak
        analytic = scipy.fft.ifft(full, axis=1, overwrite_x=True, workers=1)
        return np.ascontiguousarray(analytic.real), np.abs(analytic), n_fft

    def locate(self, samples: np.ndarray) -> Localisation:
        gcc, envelope, _ = self.correlations(samples)
        length = gcc.shape[1]
        # Coarse: the envelopes, whose peaks are as wide as 1 / bandwidth (~14 cm of path), so that small errors
        # in the microphones' positions or the speed of sound do not send the grid's best point to a side lobe
        # of the GCC's carrier (lobes ~ one wavelength, 7-14 cm, apart).
        response = envelope.ravel()[self._lag_table(length)].sum(axis=0)                 # (G,)
        best = self.grid[int(np.argmax(response))]
        # Then the GCC itself (sharp peaks): on a 1 cm grid over the envelope peak's width around the coarse
        # point (at low SNR the envelopes' peak wanders by several cm), then on the fine grid around the best.
        flat = gcc.ravel()
        position, _ = self._search(flat, length, best, self.search_radius_m, 0.01)
        position, fine_response = self._search(flat, length, position, 0.015, self.fine_step)
        coherence = float(fine_response / len(self.pairs))
        if coherence < self.min_coherence:
            return Localisation(np.full(3, np.nan), np.full((2, 2), np.nan), coherence, float("nan"))
        covariance, sigma = self._covariance(gcc, position)
        return Localisation(np.array([position[0], position[1], self.z]), covariance, coherence, sigma)

    def _search(self, flat_gcc: np.ndarray, length: int, centre, radius_m: float, step_m: float):
        """Best point of the square grid of `step_m` within `radius_m` of `centre`, by the GCCs linearly
        interpolated at each pair's fractional lag; and its response."""
        offsets = np.arange(-radius_m, radius_m + 1e-12, step_m)
        fx, fy = np.meshgrid(centre[0] + offsets, centre[1] + offsets, indexing="ij")
        points = self.arena.clip(np.column_stack([fx.ravel(), fy.ravel()]))
        lags = self.delays_s(points) * self.fs * self.interp                               # (G', P) fractional
        low = np.floor(lags).astype(np.int64)
        frac = lags - low
        base = (np.arange(len(self.pairs)) * length)[None, :]
        response = ((1 - frac) * flat_gcc[low % length + base] + frac * flat_gcc[(low + 1) % length + base]).sum(1)
        k = int(np.argmax(response))
        return points[k], float(response[k])

    def _covariance(self, gcc: np.ndarray, position: np.ndarray) -> tuple[np.ndarray, float]:
        length = gcc.shape[1]
        unit_s = 1.0 / (self.fs * self.interp)
        predicted = self.delays_s(position[None])[0] / unit_s                           # (P,) in lag units
        window = int(np.ceil(0.05 / self.c / unit_s))                                   # +-5 cm of path
        offsets = np.arange(-window, window + 1)
        idx = np.rint(predicted).astype(np.int64)[:, None] + offsets[None, :]
        rows = np.arange(len(self.pairs))[:, None]
        values = gcc[rows, idx % length]
        k = np.clip(np.argmax(values, axis=1), 1, len(offsets) - 2)
        r = np.arange(len(self.pairs))
        lp, l0, ln = values[r, k - 1], values[r, k], values[r, k + 1]
        denom = lp - 2 * l0 + ln
        delta = np.where(denom < 0, 0.5 * (lp - ln) / np.where(denom < 0, denom, -1.0), 0.0)
        measured = idx[r, k] + np.clip(delta, -0.5, 0.5)
        residual_s = (measured - predicted) * unit_s
        sigma = max(1.4826 * float(np.median(np.abs(residual_s - np.median(residual_s)))), unit_s / np.sqrt(12))
        point = np.array([position[0], position[1], self.z])
        direction = (point - self.mics) / np.linalg.norm(point - self.mics, axis=1)[:, None]
        jac = (direction[self.pairs[:, 0], :2] - direction[self.pairs[:, 1], :2]) / self.c   # (P, 2)
        inflation = len(self.pairs) / (len(self.mics) - 1)
        covariance = sigma ** 2 * inflation * np.linalg.inv(jac.T @ jac)
        covariance += np.eye(2) * (self.fine_step ** 2 / 12 + self.model_error_m ** 2)
        return covariance, sigma


class _FloorGrid:
    """The minimum of a pyroomacoustics Grid that its SRP needs: points, and a place for the values."""

    def __init__(self, points_xyz: np.ndarray):
        self.x, self.y, self.z = points_xyz.T
        self.n_points = len(points_xyz)
        self.values = np.zeros(self.n_points)

    def set_values(self, values) -> None:
        self.values = np.broadcast_to(np.asarray(values, float), (self.n_points,)).copy()


def pyroomacoustics_srp_phat(samples: np.ndarray, microphone_positions_m: np.ndarray, sample_rate_hz: int,
                             grid_xy: np.ndarray, source_height_m: float = 0.05,
                             band_hz: tuple[float, float] = (2500.0, 5000.0), nfft: int = 1024,
                             speed_of_sound_mps: float = SPEED_OF_SOUND_MPS) -> np.ndarray:
    """The peer: pyroomacoustics' SRP-PHAT (doa.srp.SRP) with near-field steering vectors on our floor grid,
    over STFT snapshots of the call. Returns the (x, y) of the best grid point."""
    from pyroomacoustics.doa.doa import ModeVector
    from pyroomacoustics.doa.srp import SRP
    from pyroomacoustics.transform.stft import analysis

    mics = np.asarray(microphone_positions_m, float).T
    srp = SRP(mics, sample_rate_hz, nfft, c=speed_of_sound_mps, dim=3,
              azimuth=np.array([0.0]), colatitude=np.array([np.pi / 2]))
    points = np.column_stack([grid_xy, np.full(len(grid_xy), source_height_m)])
    srp.grid = _FloorGrid(points)
    srp.mode_vec = ModeVector(mics, sample_rate_hz, nfft, speed_of_sound_mps, srp.grid, mode="near")
    # Its far-field vectors use tau = p.r / c, an advance (minus the delay); its near-field ones use tau =
    # distance / c, a delay, so they steer to the mirror of the source: negated here to match its convention.
    srp.mode_vec.tau = -srp.mode_vec.tau
    stft = analysis(np.asarray(samples, float), nfft, nfft // 2, win=np.hanning(nfft))   # (S, F, M)
    X = np.transpose(stft, (2, 1, 0))
    srp.freq_bins = np.arange(int(round(band_hz[0] / sample_rate_hz * nfft)),
                              int(round(band_hz[1] / sample_rate_hz * nfft)) + 1)
    srp.num_freq, srp.num_snap = len(srp.freq_bins), X.shape[2]
    srp.grid.set_values(0.0)
    srp._process(X)
    return grid_xy[int(np.argmax(srp.grid.values))]
