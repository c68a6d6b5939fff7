"""A synthetic STAG glove set, written as a ``.mat`` in exactly the real file's format.

The generator is a small physical model (``docs/data_glove.md`` has the full account):

- **Glove.** 548 sensors on a 32x32 map (:data:`GLOVE_REGIONS`): five fingers as 3-cell-wide
  strips and a palm block; the other 476 cells are padding at a constant 510.
  Cell pitch :data:`PITCH_MM`.
- **Grasp styles.** A style (:data:`STYLES`) is a set of contacts: a glove site, its share
  of the grip force, an elongation and an axis. Styles are shared between objects, so one
  frame is often ambiguous; each object (:data:`OBJECTS`) holds 2-4 styles, with a contact
  radius of curvature R and a grip force. Empty and full cola can differ only in force.
- **Contact.** Hertz: ``a = (3 F R / 4 E*)^(1/3)``, ``p(r) = p0 sqrt(1 - r^2/a^2)``, with
  ``1/R = 1/R_skin + 1/R_object`` and the footprint widened by half a cell for cell averaging.
- **Recording.** Grasp episodes (one style each, drawn from a per-recording mixture) separated
  by release and transition frames; those and a lead-in are invalid. Per recording: glove
  placement shift up to +-1 cell, sensor gain +-6%, grip force, drift under 5% per decade.
- **Sensor.** Per glove session: cell gain +-6% (part to part) and a few dead cells
  (baseline plus noise, so they still count as sensors). Per frame: force variation, a
  saturating piezoresistive response, +10% hysteresis on unloading, row/column crosstalk,
  noise, and rare short-circuit readings of 900..1000.

Everything is drawn from one ``numpy.random.Generator`` seeded by ``seed``: same seed, same bytes.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.io

from tactile_tune.data.stag import NORMALIZATIONS, GloveDataset, load_stag
from tactile_tune.errors import InputError
from tactile_tune.files import atomic_write, make_dir

GENERATOR_VERSION = 2  # bump on any change to the output: it keys the cache

# Glove layout: half-open (row0, row1, col0, col1) blocks; 17*3 + 15*3 + 16*3 + 15*3 + 13*3 + 16*20 = 548.
GLOVE_REGIONS = {
    "thumb": (12, 29, 2, 5),
    "index": (1, 16, 7, 10),
    "middle": (0, 16, 12, 15),
    "ring": (1, 16, 17, 20),
    "little": (3, 16, 22, 25),
    "palm": (16, 32, 6, 26),
}
N_SENSORS = 548
PADDING_VALUE = 510
BASELINE = 500.0
PITCH_MM = 5.5  # a finger is 3 cells (~17 mm) wide
E_STAR_MPA = 0.05  # effective modulus of skin plus glove fabric; soft, so contacts span cells
R_SKIN_MM = {"finger": 10.0, "palm": 40.0}
FPS = 7.0
RECORDINGS_PER_OBJECT = 3  # sessions on different days: 2 train, 1 test
N_BATCHES = 9  # glove sessions (days); each has its own cell gains and dead cells
BALANCED_FRACTION = 0.6

CLASSES = (
    "empty_hand", "allen_key_set", "ball", "battery", "board_eraser", "bracket", "brain_stress_toy",
    "stone_cat", "chain", "clip", "swiss_5fr_coin", "gel", "kiwano", "lotion", "mug", "multimeter",
    "pen", "safety_glasses", "scissors", "screwdriver", "spoon", "spray_can", "stapler", "tape",
    "tea_box", "empty_cola_can", "full_cola_can",
)  # fmt: skip

# Style: contacts (site, share of grip force, elongation along the axis, axis: "f" along the finger, "x" across).
STYLES = {
    "rest": (),
    "self_touch": (("thumb_d", 0.5, 1.0, "f"), ("index_d", 0.5, 1.0, "f")),
    "curl_touch": (("index_d", 0.25, 1.0, "f"), ("middle_d", 0.25, 1.0, "f"), ("palm_tc", 0.5, 2.5, "x")),
    "pinch": (("thumb_d", 0.5, 1.0, "f"), ("index_d", 0.5, 1.0, "f")),
    "tripod": (("thumb_d", 0.4, 1.0, "f"), ("index_d", 0.3, 1.0, "f"), ("middle_d", 0.3, 1.0, "f")),
    "four_pinch": (("thumb_d", 0.35, 1.0, "f"), ("index_d", 0.2, 1.0, "f"), ("middle_d", 0.2, 1.0, "f"),
                   ("ring_d", 0.15, 1.0, "f"), ("little_d", 0.1, 1.0, "f")),
    "lateral": (("thumb_d", 0.5, 1.0, "f"), ("index_m", 0.5, 1.5, "f")),
    "key_grip": (("thumb_m", 0.4, 1.3, "f"), ("index_p", 0.3, 1.3, "f"), ("palm_tl", 0.3, 1.0, "f")),
    "power_cyl": (("thumb_m", 0.15, 1.6, "f"), ("index_m", 0.1, 1.6, "f"), ("index_p", 0.1, 1.6, "f"),
                  ("middle_m", 0.1, 1.6, "f"), ("middle_p", 0.1, 1.6, "f"), ("ring_m", 0.1, 1.6, "f"),
                  ("ring_p", 0.1, 1.6, "f"), ("little_m", 0.05, 1.6, "f"), ("palm_mc", 0.2, 4.0, "x")),
    "power_small": (("thumb_d", 0.2, 1.3, "f"), ("index_d", 0.15, 1.3, "f"), ("index_m", 0.15, 1.3, "f"),
                    ("middle_m", 0.2, 1.3, "f"), ("ring_m", 0.1, 1.3, "f"), ("palm_ml", 0.2, 2.0, "x")),
    "spherical": (("thumb_d", 0.2, 1.0, "f"), ("index_d", 0.15, 1.0, "f"), ("middle_d", 0.15, 1.0, "f"),
                  ("ring_d", 0.1, 1.0, "f"), ("little_d", 0.1, 1.0, "f"), ("palm_mc", 0.3, 1.0, "f")),
    "palm_cradle": (("palm_mc", 0.5, 1.2, "x"), ("palm_bc", 0.2, 1.2, "x"), ("ring_p", 0.15, 1.0, "f"),
                    ("little_p", 0.15, 1.0, "f")),
    "flat_press": (("palm_mc", 0.3, 1.5, "x"), ("palm_ml", 0.2, 1.5, "x"), ("palm_mr", 0.2, 1.5, "x"),
                   ("index_p", 0.1, 1.0, "f"), ("middle_p", 0.1, 1.0, "f"), ("ring_p", 0.1, 1.0, "f")),
    "power_box": (("thumb_m", 0.2, 1.5, "f"), ("palm_ml", 0.2, 2.0, "f"), ("index_m", 0.15, 1.5, "f"),
                  ("middle_m", 0.15, 1.5, "f"), ("ring_m", 0.15, 1.5, "f"), ("little_m", 0.15, 1.5, "f")),
    "hook": (("index_m", 0.3, 1.5, "f"), ("middle_m", 0.3, 1.5, "f"), ("ring_m", 0.25, 1.5, "f"),
             ("little_m", 0.15, 1.5, "f")),
    "scissors_grip": (("thumb_p", 0.35, 1.2, "f"), ("index_m", 0.2, 1.2, "f"), ("middle_m", 0.3, 1.2, "f"),
                      ("ring_d", 0.15, 1.0, "f")),
}  # fmt: skip

# Object: (radius of curvature R in mm, grip force in N, styles). Similar objects share styles on purpose.
OBJECTS = {
    "empty_hand": (20.0, 0.4, ("rest", "self_touch", "curl_touch")),
    "allen_key_set": (4.0, 3.0, ("lateral", "key_grip", "power_small")),
    "ball": (35.0, 4.0, ("spherical", "palm_cradle", "tripod")),
    "battery": (7.0, 2.0, ("pinch", "tripod", "lateral")),
    "board_eraser": (60.0, 3.0, ("flat_press", "power_box", "four_pinch")),
    "bracket": (3.0, 3.0, ("lateral", "hook", "key_grip")),
    "brain_stress_toy": (25.0, 2.5, ("spherical", "palm_cradle", "tripod")),
    "stone_cat": (20.0, 6.0, ("spherical", "power_box", "four_pinch")),
    "chain": (5.0, 3.0, ("palm_cradle", "hook", "pinch")),
    "clip": (2.0, 1.5, ("pinch", "lateral")),
    "swiss_5fr_coin": (100.0, 1.2, ("pinch", "lateral", "key_grip")),
    "gel": (30.0, 2.0, ("palm_cradle", "flat_press", "four_pinch")),
    "kiwano": (35.0, 4.0, ("spherical", "palm_cradle", "four_pinch")),
    "lotion": (25.0, 4.0, ("power_cyl", "four_pinch", "flat_press")),
    "mug": (40.0, 5.0, ("hook", "power_cyl", "four_pinch")),
    "multimeter": (80.0, 5.0, ("power_box", "flat_press", "key_grip")),
    "pen": (5.0, 1.5, ("tripod", "power_small", "pinch")),
    "safety_glasses": (4.0, 1.5, ("pinch", "lateral", "hook")),
    "scissors": (5.0, 2.0, ("scissors_grip", "power_small", "lateral")),
    "screwdriver": (12.0, 3.0, ("power_cyl", "tripod", "power_small")),
    "spoon": (6.0, 1.5, ("tripod", "lateral", "power_small")),
    "spray_can": (32.0, 5.0, ("power_cyl", "hook", "four_pinch")),
    "stapler": (30.0, 5.0, ("flat_press", "power_box", "lateral")),
    "tape": (40.0, 3.0, ("four_pinch", "hook", "power_cyl", "spherical")),
    "tea_box": (80.0, 3.0, ("power_box", "four_pinch", "flat_press")),
    "empty_cola_can": (33.0, 2.0, ("power_cyl", "four_pinch", "spherical")),
    "full_cola_can": (33.0, 6.0, ("power_cyl", "four_pinch", "spherical")),
}
assert tuple(OBJECTS) == CLASSES
# Objects held exactly alike, told apart by force alone (the same can, empty and full).
SAME_GEOMETRY = {"full_cola_can": "empty_cola_can"}


@dataclass(frozen=True)
class SynthSize:
    """How big a synthetic file is; everything else is fixed by the model."""

    frames_per_recording: int

    @property
    def n_frames(self) -> int:
        return len(CLASSES) * RECORDINGS_PER_OBJECT * self.frames_per_recording


# The real file has ~1670 frames per recording (135,187 frames / 81 recordings).
SIZES = {"smoke": SynthSize(24), "quick": SynthSize(120), "paper": SynthSize(1670)}

# Sensor response, in ADC counts: a saturating piezoresistive curve above the baseline.
SIGNAL_MAX = 170.0  # counts at full saturation; the useful range ends near 650
P_REF_KPA = 12.0  # pressure at which the response reaches 63% of SIGNAL_MAX
NOISE_COUNTS = 2.0
CROSSTALK = 0.3  # share of a row's (and a column's) mean signal that leaks onto every cell of it
HYSTERESIS = 0.1  # +10% on unloading
MIN_FRAMES = 12
# Variation, as spreads: session (recording), episode (one hand placement), frame.
SHIFT_CELLS = 0.3  # glove placement: normal sigma, clipped at +-1 cell
GAIN_SPREAD = 0.06  # sensor gain, part to part and per recording
GRIP_SPREAD = 0.15  # log-normal sigma of the grip force, per recording and per frame
EPISODE_JITTER = 0.3  # contact site, cells
EPISODE_FORCE = 0.2  # log-normal sigma of the grip force of one episode
EPISODE_RADIUS = 0.15  # log-normal sigma of R: a different part of the object touches
FRAME_JITTER = 0.15  # contact site, cells, frame to frame
DRIFT_PER_DECADE = 0.05  # at most, gain change per decade of time
EPISODE_SHARE = 0.25  # log-normal sigma of each contact's force share
LIFT_PROB = 0.08  # a contact lifts off for a whole episode
VARIANT_SITE, VARIANT_SHARE = 0.8, 0.35  # per object and style: its own way of being held


def glove_mask() -> np.ndarray:
    """(32, 32) bool: the 548 sensor cells of :data:`GLOVE_REGIONS`."""
    mask = np.zeros((32, 32), bool)
    for r0, r1, c0, c1 in GLOVE_REGIONS.values():
        mask[r0:r1, c0:c1] = True
    return mask


def _sites() -> dict[str, tuple[float, float]]:
    """Contact sites (row, col): finger segments d/m/p (tip first) and a 3x3 grid on the palm."""
    sites = {}
    for name, (r0, r1, c0, _) in GLOVE_REGIONS.items():
        if name != "palm":
            length = r1 - r0
            for seg, at in (("d", 0.15), ("m", 0.5), ("p", 0.82)):
                sites[f"{name}_{seg}"] = (r0 + at * (length - 1), c0 + 1.0)
    for rk, row in (("t", 18.5), ("m", 23.5), ("b", 28.5)):
        for ck, col in (("l", 9.5), ("c", 15.5), ("r", 21.5)):
            sites[f"palm_{rk}{ck}"] = (row, col)
    return sites


def _style_tables() -> dict[str, np.ndarray]:
    """The styles as padded arrays (S, K[, 2]) so that frames can index them by style id."""
    sites = _sites()
    n_k = max(len(c) for c in STYLES.values())
    t = {
        "site": np.zeros((len(STYLES), n_k, 2)),
        "share": np.zeros((len(STYLES), n_k)),
        "elong": np.ones((len(STYLES), n_k)),
        "angle": np.zeros((len(STYLES), n_k)),
        "r_skin": np.full((len(STYLES), n_k), R_SKIN_MM["finger"]),
    }
    for s, contacts in enumerate(STYLES.values()):
        for k, (site, share, elong, axis) in enumerate(contacts):
            t["site"][s, k] = sites[site]
            t["share"][s, k] = share
            t["elong"][s, k] = elong
            t["angle"][s, k] = 0.0 if axis == "f" else np.pi / 2
            t["r_skin"][s, k] = R_SKIN_MM["palm" if site.startswith("palm") else "finger"]
    return t


def _sequence(rng: np.random.Generator, n: int, styles: np.ndarray) -> dict[str, np.ndarray]:
    """One recording's phases: lead-in, then [transition, grasp, transition, release] episodes.

    Returns per-frame arrays (n,): style id, episode id, force envelope, valid, transition.
    """
    mix = rng.dirichlet(np.full(len(styles), 1.5))  # each recording favours its own styles
    mean_len = float(np.clip(n / 10, 4, 40))
    rest = list(STYLES).index("rest")
    # Segments: (frames, style, episode, envelope, valid, transition).
    segs = [(max(1, round(0.04 * n)), rest, 0, 0.0, False, False)]
    e, total = 0, segs[0][0]
    while total < n:
        s = int(rng.choice(styles, p=mix))
        hold = int(rng.integers(np.ceil(0.5 * mean_len), np.ceil(1.5 * mean_len) + 1))
        release = int(rng.integers(0, round(0.7 * mean_len) + 1))
        segs += [
            (1, s, e, rng.uniform(0.2, 0.6), False, True),
            (hold, s, e, 1.0, True, False),
            (1, s, e, rng.uniform(0.2, 0.6), False, True),
            (release, rest, e, 0.0, False, False),
        ]
        total += hold + release + 2
        e += 1
    cols = list(zip(*segs))
    counts = np.asarray(cols[0])
    names = ("style", "episode", "env", "valid", "transition")
    return {k: np.repeat(np.asarray(v), counts)[:n] for k, v in zip(names, cols[1:])}


def _contact_pressure(
    cells: np.ndarray, centre: np.ndarray, force: np.ndarray, r_eff: np.ndarray, elong: np.ndarray, angle: np.ndarray
) -> np.ndarray:
    """Hertzian pressure in kPa on the sensor cells.

    Args:
        cells: (C, 2) row/col of the sensors. centre: (T, K, 2) contact centres in cells.
        force: (T, K) N. r_eff: (T, K) mm. elong, angle: (T, K) footprint aspect and axis.

    Returns:
        (T, C) pressure, the sum over the K contacts.
    """
    a_mm = np.cbrt(3.0 * force * r_eff / (4.0 * E_STAR_MPA))  # Hertz contact radius
    # A cell reads the mean over its area: widen the footprint by half a pitch, keep the force.
    a_mm = np.sqrt(a_mm**2 + (0.5 * PITCH_MM) ** 2)
    p0 = 3.0 * force / (2.0 * np.pi * a_mm**2 * elong) * 1e3  # MPa -> kPa
    a = (a_mm / PITCH_MM)[..., None]
    dr = cells[None, None, :, 0] - centre[..., 0:1]
    dc = cells[None, None, :, 1] - centre[..., 1:2]
    cos, sin = np.cos(angle)[..., None], np.sin(angle)[..., None]
    u = (dr * cos + dc * sin) / (a * elong[..., None])
    v = (dc * cos - dr * sin) / a
    return np.einsum("tk,tkc->tc", p0, np.sqrt(np.clip(1.0 - u * u - v * v, 0.0, None)))


def _recording(
    rng: np.random.Generator,
    obj: str,
    n: int,
    glove: dict[str, np.ndarray],
    tables: dict[str, np.ndarray],
    variant: dict[str, np.ndarray],
    cells: np.ndarray,
) -> dict[str, np.ndarray]:
    """Simulate one recording of ``obj`` on one glove session; ``variant``: :func:`_object_variant`.

    Returns per-frame arrays (n,) and ``counts``: (n, C) readings of the C sensor cells.
    """
    r_obj, grip, style_names = OBJECTS[obj]
    seq = _sequence(rng, n, np.array([list(STYLES).index(s) for s in style_names]))
    st, ep = seq["style"], seq["episode"]
    n_ep, n_k = ep.max() + 1, tables["share"].shape[1]
    ts = np.concatenate([[0.0], np.cumsum(rng.normal(1.0 / FPS, 0.01 / FPS, n - 1))])

    # Session: where the hand sits in the glove, how firmly this person grips today.
    shift = np.clip(rng.normal(0.0, SHIFT_CELLS, 2), -1.0, 1.0)
    drift = 1.0 + rng.uniform(0.0, DRIFT_PER_DECADE) * np.log10(1.0 + ts / 10.0)
    rec_gain = rng.uniform(1.0 - GAIN_SPREAD, 1.0 + GAIN_SPREAD) * drift
    rec_grip = grip * rng.lognormal(0.0, GRIP_SPREAD)
    # Episode: one placement of the hand on the object.
    ep_jitter = rng.normal(0.0, EPISODE_JITTER, (n_ep, n_k, 2))
    ep_share = rng.lognormal(0.0, EPISODE_SHARE, (n_ep, n_k)) * (rng.random((n_ep, n_k)) > LIFT_PROB)
    ep_force = rng.lognormal(0.0, EPISODE_FORCE, n_ep)
    ep_radius = rng.lognormal(0.0, EPISODE_RADIUS, n_ep)

    centre = variant["site"][st] + shift + ep_jitter[ep] + rng.normal(0.0, FRAME_JITTER, (n, n_k, 2))
    force = (rec_grip * ep_force[ep] * seq["env"] * rng.lognormal(0.0, GRIP_SPREAD, n))[:, None]
    force = force * variant["share"][st] * ep_share[ep]
    r_eff = 1.0 / (1.0 / tables["r_skin"][st] + 1.0 / (r_obj * ep_radius[ep])[:, None])
    p = np.concatenate([
        _contact_pressure(cells, centre[i:i + 256], force[i:i + 256], r_eff[i:i + 256],
                          tables["elong"][st[i:i + 256]], tables["angle"][st[i:i + 256]])
        for i in range(0, n, 256)
    ])  # fmt: skip
    p[1:] += HYSTERESIS * np.clip(p[:-1] - p[1:], 0.0, None)  # unloading reads high

    gain = glove["gain"][None] * rec_gain[:, None]
    signal = SIGNAL_MAX * (1.0 - np.exp(-gain * p / P_REF_KPA)) * ~glove["dead"]
    noise = rng.normal(0.0, NOISE_COUNTS, p.shape)
    counts = BASELINE + glove["offset"] + signal + _crosstalk(signal, cells) + noise
    _short_circuits(rng, counts, cells)
    return dict(seq, ts=ts, counts=np.clip(np.rint(counts), 0, 1000).astype(np.int16))


def _object_variant(rng: np.random.Generator, tables: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """How one object is held within each style: its own sites (S, K, 2) and force shares (S, K).

    A mug and a spray can are both held in a power grasp, but the object's size and shape move
    the contacts and shift the force between fingers; this is what a frame can tell apart.
    """
    share = tables["share"] * rng.lognormal(0.0, VARIANT_SHARE, tables["share"].shape)
    share /= np.maximum(share.sum(1, keepdims=True), 1e-12)
    return {"site": tables["site"] + rng.normal(0.0, VARIANT_SITE, tables["site"].shape), "share": share}


def _crosstalk(signal: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """(T, C) ghost signal of a passive row/column array: each line's mean leaks onto the line."""
    rows = np.zeros((len(signal), 32))
    cols = np.zeros((len(signal), 32))
    for i in range(32):  # 32 small reductions beat building the (T, 32, 32) map for every frame
        rows[:, i] = signal[:, cells[:, 0] == i].sum(1)
        cols[:, i] = signal[:, cells[:, 1] == i].sum(1)
    return CROSSTALK / 32.0 * (rows[:, cells[:, 0]] + cols[:, cells[:, 1]])


def _short_circuits(rng: np.random.Generator, counts: np.ndarray, cells: np.ndarray) -> None:
    """Rare artefacts in place: single cells, and now and then a whole row, reading 900..1000."""
    hit = rng.random(counts.shape) < 3e-5
    row_frames = np.flatnonzero(rng.random(len(counts)) < 1e-3)
    for t in row_frames:
        hit[t] |= cells[:, 0] == rng.integers(32)
    counts[hit] = rng.uniform(900.0, 1000.0, hit.sum())


def generate(path: Path, seed: int = 0, frames_per_recording: int = SIZES["quick"].frames_per_recording) -> None:
    """Write a synthetic STAG ``metadata.mat`` to ``path`` (fields as in the real file).

    27 objects x 3 recordings (2 train, 1 test) x ``frames_per_recording`` frames.

    Raises:
        InputError: ``frames_per_recording`` below :data:`MIN_FRAMES`.
    """
    if frames_per_recording < MIN_FRAMES:
        raise InputError(f"frames_per_recording must be at least {MIN_FRAMES}, got {frames_per_recording}")
    rng = np.random.default_rng(seed)
    cells = np.argwhere(glove_mask())
    tables = _style_tables()
    gloves = [
        {"gain": rng.normal(1.0, GAIN_SPREAD, len(cells)), "offset": rng.normal(0.0, 2.0, len(cells)),
         "dead": rng.random(len(cells)) < 0.01}
        for _ in range(N_BATCHES)
    ]  # fmt: skip
    variants = {obj: _object_variant(rng, tables) for obj in CLASSES}
    variants.update({obj: variants[twin] for obj, twin in SAME_GEOMETRY.items()})
    recs, meta = [], []
    for o, obj in enumerate(CLASSES):
        batches = rng.choice(N_BATCHES, RECORDINGS_PER_OBJECT, replace=False)
        for k, b in enumerate(batches):
            recs.append(_recording(rng, obj, frames_per_recording, gloves[b], tables, variants[obj], cells))
            meta.append((o, int(b), int(k == RECORDINGS_PER_OBJECT - 1), f"{obj}_{k}"))
    _write(Path(path), _fields(rng, recs, meta, cells))


def _fields(rng: np.random.Generator, recs: list[dict], meta: list[tuple], cells: np.ndarray) -> dict[str, np.ndarray]:
    """Stack the recordings into the real file's fields and draw the balanced subset.

    ``meta`` holds one (object id, batch id, split id, name) per recording.
    """
    n = len(recs[0]["ts"])
    pressure = np.full((n * len(recs), 32, 32), PADDING_VALUE, np.int16)
    pressure[:, cells[:, 0], cells[:, 1]] = np.concatenate([r["counts"] for r in recs])

    def per_frame(col: int) -> np.ndarray:
        return np.repeat(np.array([m[col] for m in meta], np.int32), n)

    obj, split = per_frame(0), per_frame(2)
    valid = np.concatenate([r["valid"] for r in recs])
    transition = np.concatenate([r["transition"] for r in recs])
    balanced = np.zeros_like(valid)
    for s in (0, 1):  # the same count for every class within a split, as in the real file
        pools = [np.flatnonzero(valid & (obj == c) & (split == s)) for c in range(len(CLASSES))]
        k = int(BALANCED_FRACTION * min(len(p) for p in pools))
        for pool in pools:
            balanced[rng.choice(pool, k, replace=False)] = True
    return {
        "pressure": pressure,
        "objectId": obj,
        "recordingId": np.repeat(np.arange(len(recs), dtype=np.int32), n),
        "batchId": per_frame(1),
        "splitId": split,
        "hasValidLabel": valid,
        "isBalanced": balanced,
        "isGrasp": valid & (obj != 0),
        "isTransition": transition,
        "frame": np.tile(np.arange(n, dtype=np.int32), len(recs)),
        "ts": np.concatenate([r["ts"] for r in recs]),
        "objects": np.array(CLASSES, dtype=object),
        "recordings": np.array([m[3] for m in meta], dtype=object),
        "splits": np.array(["train", "test"], dtype=object),
        "batches": np.array([f"day_{b}" for b in range(N_BATCHES)], dtype=object),
    }


def _write(path: Path, fields: dict[str, np.ndarray]) -> None:
    def write(f):
        scipy.io.savemat(f, fields)
        # savemat stamps the creation time into the 116-byte text header; a fixed text makes the
        # file, and so its fingerprint, a function of the seed alone.
        f.seek(0)
        f.write(f"MATLAB 5.0 MAT-file, tactile_tune glove_synth v{GENERATOR_VERSION}".ljust(116).encode("ascii"))

    # Aside, then renamed: an interrupted run (or a full disk) never leaves a half file.
    atomic_write(path, write)


def synthetic_dataset(
    cache_dir: Path, profile: str = "quick", seed: int = 0, normalization: str = "stag"
) -> GloveDataset:
    """The synthetic set of size ``profile`` (a key of :data:`SIZES`), generated once and cached.

    A cache file that does not load (empty after a crash, truncated) is generated again.

    Raises:
        InputError: unknown ``profile`` or ``normalization``; a cache folder or file that
            cannot be written.
    """
    if profile not in SIZES:
        raise InputError(f"unknown synthetic glove profile '{profile}' (choose from {', '.join(SIZES)})")
    if normalization not in NORMALIZATIONS:  # before the cache is read: not a damaged cache
        raise InputError(f"unknown normalization {normalization!r}; known: {', '.join(NORMALIZATIONS)}")
    path = make_dir(Path(cache_dir)) / f"glove_synth_v{GENERATOR_VERSION}_{profile}_seed{seed}.mat"
    if path.exists():
        try:
            return load_stag(path, source="synthetic", normalization=normalization)
        except InputError as e:  # our cache, damaged (empty after a crash, say): made again
            print(
                f"warning: {str(e).replace('data file', 'the cache', 1)}; generating it again",
                file=sys.stderr,
                flush=True,
            )
    generate(path, seed=seed, frames_per_recording=SIZES[profile].frames_per_recording)
    return load_stag(path, source="synthetic", normalization=normalization)
