"""A synthetic stand-in for the material set, in its format (``data/materials.py``).

:func:`synthetic_materials` builds a physically motivated stand-in (see
``docs/data_materials.md``): every material is a point in one parametric family
(grating periods, a ``1/f^s`` background, roughness, Stribeck stick-slip,
compliance), every sample a fresh draw of force, speed, contact position and
texture phase.  It is deterministic from its seed and cached as ``.npz``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from tactile_tune.data.materials import (
    GRID,
    MIN_LENGTH,
    SAMPLE_LENGTH,
    SAMPLE_RATE_HZ,
    MaterialDataset,
    fingerprint,
    read_npz,
    validate,
)
from tactile_tune.errors import InputError
from tactile_tune.files import atomic_write, make_dir

SLIDE_SPEED_MM_S = 30.0
NORMAL_FORCE_N = 1.0
# choice: taxel pitch of the 4x4 skin; it sets the time lag between taxel rows
# along the sliding direction (2 mm at 30 mm/s -> 50 samples).
TAXEL_PITCH_MM = 2.0
# Bump when the synthetic model changes, so stale caches are not reused.
# v2 (2026-12-17): the finger resonance is the sensor's, drawn per sample, not a line per material.
GENERATOR_VERSION = 2
# Counts per unit relative pressure (peak ~ 50-100 counts at 1 N) and the sensor noise.
SIGNAL_SCALE = 200.0
NOISE_COUNTS = 0.5
# choice: the finger/skin resonance that each slip rings (docs/data_materials.md).  It belongs to
# the finger and the skin, so it is the same for every material: a nominal frequency and decay
# time at 1 N, a Hertz-like stiffening with force (f ~ k^(1/2) ~ F^(1/6)), and a per-contact
# spread (log-normal sigma) for the skin's state: pre-load, temperature, where on the tip it touches.
RING_HZ = 150.0
RING_DECAY_S = 0.011
RING_FORCE_EXPONENT = 1.0 / 6.0
RING_HZ_SPREAD = 0.1
RING_DECAY_SPREAD = 0.25

# Anchors per material: (name, grating period in mm (0: none), roughness 0..1,
# compliance 0..1 (0 rigid, 1 foam), stickiness 0..1).  A ``*_reverse`` entry
# (None anchors) is the other side of the entry before it: a near twin.
_MATERIALS: tuple[tuple[str, float | None, float | None, float | None, float | None], ...] = (
    ("jersey", 0.6, 0.5, 0.5, 0.3),
    ("jersey_reverse", None, None, None, None),
    ("cotton_fabric", 0.4, 0.45, 0.4, 0.3),
    ("cotton_fabric_reverse", None, None, None, None),
    ("linen_smooth", 0.5, 0.35, 0.3, 0.25),
    ("linen_smooth_reverse", None, None, None, None),
    ("linen_rough", 0.9, 0.7, 0.35, 0.3),
    ("denim", 0.7, 0.6, 0.3, 0.35),
    ("denim_reverse", None, None, None, None),
    ("silk", 0.2, 0.15, 0.2, 0.1),
    ("velvet", 0.0, 0.3, 0.6, 0.5),
    ("fleece", 0.0, 0.4, 0.8, 0.4),
    ("felt", 0.0, 0.45, 0.7, 0.45),
    ("towel", 1.5, 0.75, 0.8, 0.3),
    ("carpet_rough", 2.5, 0.95, 0.65, 0.2),
    ("carpet_smooth", 1.2, 0.6, 0.6, 0.25),
    ("reflecting_fabric", 0.3, 0.3, 0.25, 0.55),
    ("leather", 0.0, 0.3, 0.35, 0.7),
    ("suede", 0.0, 0.45, 0.45, 0.6),
    ("wood", 1.0, 0.4, 0.05, 0.4),
    ("wood_varnished", 1.1, 0.15, 0.05, 0.75),
    ("cork", 0.0, 0.55, 0.45, 0.5),
    ("carton", 0.0, 0.35, 0.2, 0.4),
    ("corrugated_cardboard", 3.0, 0.5, 0.3, 0.35),
    ("paper", 0.0, 0.2, 0.15, 0.35),
    ("sandpaper_fine", 0.0, 0.9, 0.02, 0.2),
    ("metal", 0.0, 0.05, 0.0, 0.6),
    ("metal_brushed", 0.25, 0.2, 0.0, 0.5),
    ("glass", 0.0, 0.02, 0.0, 0.9),
    ("plastic_smooth", 0.0, 0.05, 0.05, 0.8),
    ("plastic_ribbed", 2.0, 0.5, 0.05, 0.5),
    ("rubber_smooth", 0.0, 0.08, 0.5, 0.95),
    ("rubber_rough_horizontal", 1.8, 0.6, 0.5, 0.7),
    ("rubber_rough_vertical", 0.0, 0.35, 0.5, 0.75),
    ("foam", 0.0, 0.3, 1.0, 0.4),
    ("sponge", 0.0, 0.6, 0.95, 0.35),
)

MATERIAL_NAMES: tuple[str, ...] = tuple(m[0] for m in _MATERIALS)
NEAR_TWINS: tuple[tuple[str, str], ...] = tuple(
    (MATERIAL_NAMES[i - 1], m[0]) for i, m in enumerate(_MATERIALS) if m[1] is None
)

# The per-material parameters of the family, in this order.
_PARAMS = (
    "period_mm",  # dominant grating period; 0 = no grating
    "period2_ratio",  # second (weft) period / first
    "peak_weight",  # share of texture power in the grating peaks
    "peak_q",  # relative bandwidth of a grating peak
    "harmonic_decay",  # harmonic h has amplitude h^-decay
    "exponent_s",  # background power spectrum ~ 1/f^s
    "roughness",  # texture RMS relative to the static pressure
    "coherence",  # share of the texture common to all taxel columns
    "compliance",  # contact radius, pressure rise time, high-frequency damping
    "delta_mu",  # mu_s - mu_k: stick-slip drop
    "mu_k",  # kinetic friction: static tilt of the pressure map
    "v_stribeck_mm_s",  # Stribeck velocity: stick-slip fades above it
    "stiffness_n_m",  # tangential contact stiffness
    "slip_jitter",  # irregularity of the stick-slip period
)


# v1 drew a resonance per material (80-250 Hz, decay 4-30 ms; its last two parameters).  The
# resonance is the sensor's now (_ring), but the draws stay, so every other parameter is as in v1.
_V1_RING_DRAWS = 2


def _material_params(seed: int) -> np.ndarray:
    """Parameters of the 36 materials, shape (36, len(_PARAMS)), deterministic from seed."""
    rng = np.random.default_rng([seed, 0x3A7E])
    out = np.zeros((len(_MATERIALS), len(_PARAMS)))
    for k, (_, period, rough, comp, stick) in enumerate(_MATERIALS):
        if period is None:
            # The reverse side: the same weave/material seen from behind, so nearly
            # the same parameters, a little more or less rough and compliant.
            base = out[k - 1].copy()
            jitter = np.exp(rng.normal(0.0, 0.06, size=len(_PARAMS) + _V1_RING_DRAWS))[: len(_PARAMS)]
            twin = base * jitter
            twin[_PARAMS.index("coherence")] = min(twin[_PARAMS.index("coherence")], 0.95)
            twin[_PARAMS.index("compliance")] = min(twin[_PARAMS.index("compliance")], 1.0)
            out[k] = twin
            continue
        j = rng.uniform
        grating = period > 0
        out[k] = (
            period * np.exp(rng.normal(0, 0.1)) if grating else 0.0,
            j(1.3, 2.2) if grating else 0.0,
            j(0.35, 0.8) if grating else 0.0,
            j(0.03, 0.15),
            j(0.5, 2.0),
            j(0.6, 2.4),
            0.01 + 0.25 * rough * np.exp(rng.normal(0, 0.1)),
            j(0.2, 0.9),
            float(np.clip(comp + rng.normal(0, 0.03), 0.0, 1.0)),
            0.05 + 0.75 * stick * np.exp(rng.normal(0, 0.1)),
            j(0.2, 1.2),
            j(20.0, 60.0),
            1e3 * j(0.6, 1.6) * (1.3 - 0.6 * comp),
            j(0.08, 0.5),
        )
        rng.uniform(size=_V1_RING_DRAWS)
    return out


def _lowpass_noise(rng: np.random.Generator, shape: tuple[int, ...], cutoff_hz: float, n: int) -> np.ndarray:
    """Unit-variance Gaussian noise band-limited below ``cutoff_hz``, shape (*shape, n)."""
    n_fft = 1 << (n - 1).bit_length()
    f = np.fft.rfftfreq(n_fft, 1.0 / SAMPLE_RATE_HZ)
    coef = rng.standard_normal((*shape, f.size)) + 1j * rng.standard_normal((*shape, f.size))
    coef *= np.exp(-0.5 * (f / cutoff_hz) ** 2)
    coef[..., 0] = 0.0
    sig = np.fft.irfft(coef, n_fft, axis=-1)[..., :n]
    return sig / (sig.std(axis=-1, keepdims=True) + 1e-12)


# Samples are taken at different places on a material, which is not
# homogeneous: each sample gets its own local parameters, spread around the
# material's by these amounts (log-normal sigma, or additive for the last three).
_LOCAL_SPREAD = {
    "period_mm": 0.05,
    "roughness": 0.35,
    "delta_mu": 0.25,
    "mu_k": 0.2,
    "stiffness_n_m": 0.15,
    "peak_weight": 0.2,
    "exponent_s": 0.15,
    "coherence": 0.1,
    "compliance": 0.04,
}
_ADDITIVE = ("exponent_s", "coherence", "compliance")


def _local_params(p: dict[str, float], n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Per-sample parameters, each of shape (n,): the material's, spread by :data:`_LOCAL_SPREAD`."""
    q = {k: np.full(n, v) for k, v in p.items()}
    for k, sigma in _LOCAL_SPREAD.items():
        z = rng.standard_normal(n)
        q[k] = q[k] + sigma * z if k in _ADDITIVE else q[k] * np.exp(sigma * z)
    q["coherence"] = np.clip(q["coherence"], 0.0, 1.0)
    q["compliance"] = np.clip(q["compliance"], 0.0, 1.0)
    q["peak_weight"] = np.clip(q["peak_weight"], 0.0, 0.95)
    return q


def _texture_spectrum(q: dict[str, np.ndarray], f: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """Amplitude spectrum of the sliding texture, shape (n_samples, n_freq).

    A grating of period lambda scanned at speed v gives f = v / lambda; a change
    of speed shifts the whole spectrum multiplicatively, so the spectrum is a
    function of ``g = f * v0 / v``.  The background is a power law, power
    ~ 1/f^s.  Each sample's spectrum has unit power here; intensity and
    compliance damping are applied by the caller.
    """
    g = f[None, :] * (SLIDE_SPEED_MM_S / speed[:, None])  # frequency at the nominal speed
    amp = (np.maximum(g, 1.0) / 10.0) ** (-q["exponent_s"][:, None] / 2.0)
    amp[:, f < 1.0] = 0.0
    amp /= np.sqrt((amp**2).sum(axis=1, keepdims=True))
    if q["period_mm"][0] <= 0:
        return amp
    peaks = np.zeros_like(amp)
    for period, weight in ((q["period_mm"], 1.0), (q["period_mm"] * q["period2_ratio"], 0.5)):
        f1 = (SLIDE_SPEED_MM_S / period)[:, None]
        for h in range(1, 6):
            width = q["peak_q"][:, None] * h * f1
            decay = h ** (-q["harmonic_decay"][:, None])
            peaks += weight * decay * np.exp(-0.5 * ((g - h * f1) / width) ** 2)
    peaks /= np.sqrt((peaks**2).sum(axis=1, keepdims=True)) + 1e-12
    w = q["peak_weight"][:, None]
    return np.sqrt((1 - w) * amp**2 + w * peaks**2)


def _synthesise_class(
    p: dict[str, float], n: int, length: int, rng: np.random.Generator, skin_gain: np.ndarray
) -> np.ndarray:
    """``n`` samples of one material, shape (n, length, 4, 4) float32.

    Each part below draws from ``rng`` in turn; the order of the calls is the order of the
    draws, so it is part of the output (and of every cache and recorded result keyed by it).
    """
    q = _local_params(p, n, rng)
    force, speed, centre = _sample_conditions(n, rng)
    tex = _texture(q, force, speed, length, rng)
    ft, ring = _stick_slip(p, q, force, speed, length, rng)
    load, tilt, along = _contact(q, force, centre)
    static = _static_pressure(q, length, rng)

    # Compose as batched matrix products (fast, float32): temporal components
    # (n, L, 3) times their spatial loadings (n, 3, 16), plus the texture.
    comps = np.stack([static, ft, ring], axis=-1).astype(np.float32)  # (n, L, 3)
    loadings = np.stack([load * (1.0 + tilt.reshape(n, -1)), load * 0.5 * along.reshape(n, -1), load], axis=1).astype(
        np.float32
    )  # (n, 3, 16)
    pressure = comps @ loadings  # (n, L, 16)
    tex_flat = tex.transpose(0, 3, 1, 2).reshape(n, length, -1).astype(np.float32)  # (n, L, 16)
    pressure += tex_flat * load[:, None, :].astype(np.float32)
    return _skin(pressure, skin_gain, rng).reshape(n, length, *GRID)


def _taxel_grid() -> tuple[np.ndarray, np.ndarray]:
    """Row and column index of every taxel, each of shape (4, 4)."""
    return np.meshgrid(np.arange(GRID[0], dtype=float), np.arange(GRID[1], dtype=float), indexing="ij")


def _sample_conditions(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per sample: force within 20% of 1 N, speed 3 cm/s +- 10% (s.d.), contact position (n, 2)."""
    force = NORMAL_FORCE_N * (1.0 + rng.uniform(-0.2, 0.2, n))
    speed = SLIDE_SPEED_MM_S * np.clip(1.0 + 0.1 * rng.standard_normal(n), 0.75, 1.25)
    centre = np.clip(1.5 + 0.45 * rng.standard_normal((n, 2)), 0.3, 2.7)
    return force, speed, centre


def _texture(
    q: dict[str, np.ndarray], force: np.ndarray, speed: np.ndarray, length: int, rng: np.random.Generator
) -> np.ndarray:
    """The texture each taxel reads, relative to its static load, shape (n, rows, cols, length).

    FFT synthesis with random phases.  One profile shared by the columns
    (coherence) plus one per column; the rows read the same profile with a lag
    of pitch / v along the sliding direction.
    """
    fs = SAMPLE_RATE_HZ
    n = len(speed)
    rows = np.arange(GRID[0], dtype=float)
    lag = TAXEL_PITCH_MM / speed * fs  # samples per row, (n,)
    ext = length + int(np.ceil(lag.max())) * (GRID[0] - 1) + 1
    n_fft = 1 << (ext - 1).bit_length()
    f = np.fft.rfftfreq(n_fft, 1.0 / fs)
    amp = _texture_spectrum(q, f, speed)
    # Compliance damps high frequencies (soft materials act as a low-pass).
    f_cut = 40.0 + 320.0 * (1.0 - q["compliance"][:, None]) ** 1.5
    amp = amp * (1.0 + (f[None, :] / f_cut) ** 4) ** -0.5
    coef = rng.standard_normal((n, 1 + GRID[1], f.size)) + 1j * rng.standard_normal((n, 1 + GRID[1], f.size))
    prof = np.fft.irfft(coef * amp[:, None, :], n_fft, axis=-1)[..., :ext]
    prof *= n_fft / 2.0  # unit variance for a unit-power spectrum
    c = q["coherence"][:, None, None]
    cols = np.sqrt(c) * prof[:, :1] + np.sqrt(1 - c) * prof[:, 1:]  # (n, 4 cols, ext)
    idx = np.rint(lag[:, None, None] * rows[None, :, None]).astype(int) + np.arange(length)[None, None, :]
    tex = np.take_along_axis(cols[:, None, :, :], idx[:, :, None, :], axis=-1)  # (n, rows, cols, L)
    # Faster and harder is more intense; the local roughness also wanders along the path.
    intensity = q["roughness"] * (speed / SLIDE_SPEED_MM_S) * np.sqrt(force / NORMAL_FORCE_N)
    patchy = np.exp(0.25 * _lowpass_noise(rng, (n,), 1.5, length))
    tex *= (intensity[:, None] * patchy)[:, None, None, :]
    return tex


def _stick_slip(
    p: dict[str, float],
    q: dict[str, np.ndarray],
    force: np.ndarray,
    speed: np.ndarray,
    length: int,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """The tangential stick-slip force and the finger's ringing after each slip, each (n, length).

    The tangential force builds at k v until it exceeds the static friction,
    then drops by (mu_s - mu_k) W: a sawtooth of frequency k v / ((mu_s - mu_k) W)
    whose amplitude fades with speed (Stribeck).  Both are relative to the static pressure.
    Each slip rings the finger's own resonance (:func:`_ring`): the material sets when and how
    hard, not at what frequency.
    """
    fs = SAMPLE_RATE_HZ
    n = len(speed)
    dmu = q["delta_mu"]
    f_ss = q["stiffness_n_m"] * (speed * 1e-3) / (dmu * force)  # (n,)
    f_ss = np.clip(f_ss, 5.0, fs / 2.5)
    rate = f_ss[:, None] * np.clip(1.0 + p["slip_jitter"] * _lowpass_noise(rng, (n,), 15.0, length), 0.2, None)
    phase = rng.uniform(0, 1, (n, 1)) + np.cumsum(rate, axis=1) / fs
    stribeck = np.exp(-((speed / p["v_stribeck_mm_s"]) ** 2))
    ss_amp = dmu * (force / NORMAL_FORCE_N) * stribeck  # relative to the static pressure
    saw = (phase % 1.0) - 0.5
    slips = np.diff(np.floor(phase), axis=1, prepend=np.floor(phase[:, :1])) > 0
    kernel = _ring(force, rng)  # (n, K)
    n_conv = 1 << (length + kernel.shape[1] - 1).bit_length()
    ring = np.fft.irfft(np.fft.rfft(slips.astype(float), n_conv) * np.fft.rfft(kernel, n_conv), n_conv)[:, :length]
    ring *= ss_amp[:, None] * 0.4
    ft = saw * ss_amp[:, None]  # tangential stick-slip force, relative
    return ft, ring


def _ring(force: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The impulse response of the finger and its skin, one per sample, shape (n, K).

    A damped sine at the sensor's resonance: :data:`RING_HZ` at 1 N, stiffening with the
    contact force as a Hertz contact does, and spread per contact for the skin's state; its
    decay time is spread per contact too.  No material parameter enters.
    """
    n = len(force)
    f_ring = RING_HZ * (force / NORMAL_FORCE_N) ** RING_FORCE_EXPONENT * np.exp(RING_HZ_SPREAD * rng.standard_normal(n))
    decay = RING_DECAY_S * np.exp(RING_DECAY_SPREAD * rng.standard_normal(n))
    k_t = np.arange(int(0.1 * SAMPLE_RATE_HZ)) / SAMPLE_RATE_HZ
    return np.exp(-k_t[None, :] / decay[:, None]) * np.sin(2 * np.pi * f_ring[:, None] * k_t[None, :])


def _contact(
    q: dict[str, np.ndarray], force: np.ndarray, centre: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The static load of each taxel in counts (n, 16), its friction tilt (n, 4, 4) and the
    taxels' position along the sliding direction, in contact radii (n, 4, 4).

    A roughly Hertzian patch; compliant materials spread the load.  Its radius
    grows like F^(1/3); the peak pressure is ~ F / a^2.
    """
    n = len(force)
    radius = (1.6 + 0.9 * q["compliance"]) * (force / NORMAL_FORCE_N) ** (1 / 3)  # in taxels
    gi, gj = _taxel_grid()
    r2 = (gi[None] - centre[:, 0, None, None]) ** 2 + (gj[None] - centre[:, 1, None, None]) ** 2
    patch = np.sqrt(np.clip(1.0 - r2 / radius[:, None, None] ** 2, 0.0, 1.0))  # (n, 4, 4)
    p0 = force / radius**2
    # Friction tilts the load towards the leading rows; stick-slip modulates the tilt.
    along = (gi[None] - centre[:, 0, None, None]) / radius[:, None, None]  # (n, 4, 4)
    tilt = 0.25 * q["mu_k"][:, None, None] * along
    load = (SIGNAL_SCALE * p0[:, None, None] * patch).reshape(n, -1)  # (n, 16)
    return load, tilt, along


def _static_pressure(q: dict[str, np.ndarray], length: int, rng: np.random.Generator) -> np.ndarray:
    """The static pressure over time, relative, shape (n, length).

    The pad is still settling (rise time grows with compliance) and the force
    controller wanders slowly by a few percent.
    """
    n = len(q["compliance"])
    t = np.arange(length) / SAMPLE_RATE_HZ
    tau = 0.03 + 0.5 * q["compliance"]
    t0 = rng.uniform(0.1, 0.6, n)
    rise = 1.0 - 0.5 * np.exp(-(t0[:, None] + t[None, :]) / tau[:, None])
    wander = 1.0 + 0.03 * _lowpass_noise(rng, (n,), 2.0, length)
    return rise * wander


def _skin(pressure: np.ndarray, skin_gain: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """What the skin reports for a pressure of shape (n, L, 16): counts, the same shape.

    Fixed taxel gains (part-to-part) and a per-sample drift, then passive
    row-column crosstalk (a taxel picks up a little of its row and column), and
    white noise; counts cannot go negative.
    """
    n = len(pressure)
    gi, gj = _taxel_grid()
    same_row = gi.reshape(-1)[:, None] == gi.reshape(-1)[None, :]
    same_col = gj.reshape(-1)[:, None] == gj.reshape(-1)[None, :]
    crosstalk = np.eye(16) + 0.05 / 6.0 * ((same_row | same_col) & ~np.eye(16, dtype=bool))
    drift = 1.0 + 0.02 * rng.standard_normal((n, 1, 1))
    mix = (skin_gain.reshape(-1)[:, None] * crosstalk)[None] * drift  # (n, 16, 16)
    out = pressure @ mix.astype(np.float32)
    out += (NOISE_COUNTS * rng.standard_normal(out.shape)).astype(np.float32)
    np.clip(out, 0.0, None, out=out)
    return out


def generate_materials(seed: int = 0, samples_per_class: int = 100, length: int = SAMPLE_LENGTH) -> MaterialDataset:
    """Synthesise the 36-material set in memory (no cache); see :func:`synthetic_materials`."""
    if samples_per_class < 2:
        raise InputError(f"samples_per_class must be >= 2, got {samples_per_class}")
    if length < MIN_LENGTH:
        raise InputError(f"length must be >= {MIN_LENGTH}, got {length}")
    params = _material_params(seed)
    skin_gain = 1.0 + 0.06 * np.random.default_rng([seed, 0x5C1]).standard_normal(GRID)
    X = np.empty((len(_MATERIALS) * samples_per_class, length, *GRID), dtype=np.float32)
    for k in range(len(_MATERIALS)):
        p = dict(zip(_PARAMS, params[k]))
        rng = np.random.default_rng([seed, 0xDA7A, k])
        X[k * samples_per_class : (k + 1) * samples_per_class] = _synthesise_class(
            p, samples_per_class, length, rng, skin_gain
        )
    y = np.repeat(np.arange(len(_MATERIALS), dtype=np.int64), samples_per_class)
    return MaterialDataset(
        X=X, y=y, classes=MATERIAL_NAMES, source="synthetic", fingerprint=fingerprint(X, y, MATERIAL_NAMES)
    )


def synthetic_materials(
    cache_dir: Path, seed: int = 0, samples_per_class: int = 100, length: int = SAMPLE_LENGTH
) -> MaterialDataset:
    """The synthetic 36-material set, generated once and cached as ``.npz`` in ``cache_dir``.

    Deterministic from ``seed``.  The cache file is written to a temporary file
    and moved into place with ``os.replace``, so concurrent callers never see a
    half-written file; an unreadable or swapped cache is regenerated, with a warning.

    Returns:
        a :class:`MaterialDataset` with X of shape (36 * samples_per_class, length, 4, 4).
    """
    cache_dir = Path(cache_dir)
    name = f"materials_v{GENERATOR_VERSION}_seed{seed}_n{samples_per_class}_len{length}.npz"
    target = cache_dir / name
    if target.is_file():
        ds, why = _cached(target, name, samples_per_class)
        if ds is not None:
            return ds
        # Our cache, damaged or swapped: made again, and said so (README, "What the tool promises").
        print(f"warning: the material cache {target} {why}; generating it again", file=sys.stderr, flush=True)
    ds = generate_materials(seed=seed, samples_per_class=samples_per_class, length=length)
    make_dir(cache_dir)  # a folder or a disk that refuses: one line naming the path
    atomic_write(target, lambda fh: np.savez(fh, X=ds.X, y=ds.y, classes=np.array(ds.classes)))
    return ds


def _cached(target: Path, name: str, samples_per_class: int) -> tuple[MaterialDataset | None, str]:
    """The cached set, read without pickle as any user file is; or None and why it is unusable."""
    try:
        ds = validate(read_npz(target), source="synthetic", where=name)
    except InputError as e:
        return None, f"is damaged ({str(e).removeprefix(f'materials file {name}: ').split('; ')[0]})"
    if ds.classes != MATERIAL_NAMES or ds.X.shape[0] != len(MATERIAL_NAMES) * samples_per_class:
        return None, f"holds another set ({len(ds.classes)} classes, {ds.X.shape[0]} samples)"
    return ds, ""
