"""Learning compliant-motion parameters from one demonstration: pure functions.

This follows the paper's section III-B and its reference [8] (Suomalainen and Kyrki, "Learning
6-D compliant motion primitives from demonstration", arXiv 1809.01561). The paper states
*what* is learned: a desired direction of translation ``v_d`` from the intersection of friction
sectors, an optional desired direction of rotation, and the compliant axes by PCA of the motion
outside ``v_d`` with the Bayesian Information Criterion choosing how many are compliant. Every
choice the paper leaves open is a field of :class:`LearnerSettings`, with its unit and why.

Input is :class:`Samples`: the follower's CoC (the wrist, as in the paper) at the control rate,
and the environment wrench *on the tool* in the tool frame about the CoC. The cell's recordings
hold both the F/T reading and the paper's estimate (minus the follower's commanded controller
wrench); which one is used is chosen where the samples are made
(:meth:`~compliant_cell.learner.demo_file.Demo.samples`; ``cell learn --wrench``).

Vectors that come out (directions and axes) are unit 3-vectors in the tool frame. Axes have no
sign; they are returned with their largest component positive.
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.signal import butter, filtfilt
from scipy.spatial.transform import Rotation
from sklearn.decomposition import PCA

from ..protocol import LearnedSummary
from .samples import LearnError, Samples

__all__ = [
    "LearnerSettings", "Samples", "LearnError", "NoContact", "Sector", "AxesFit", "Learned",
    "preprocess", "sector_constraints", "chebyshev_direction", "compliant_axes", "learn",
    "intent_direction", "quiet_level",
]


class NoContact(LearnError):
    """The demonstration never touched anything: no compliant axes can be learned."""


@dataclass(frozen=True)
class LearnerSettings:
    """The choices the paper leaves open, each in one place, with its unit and reason."""

    #: Low-pass cut-off of positions, orientations and wrenches (Hz): above the hand's intent
    #: (< 5 Hz) and below physiological tremor (8-12 Hz) would be ideal; 15 Hz keeps contact
    #: transients and removes sensor noise (a 10-20 Hz low-pass).
    cutoff_hz: float = 15.0
    #: Angular velocity (for the work of the applied torque) by central differences over this
    #: window (s) (20-50 ms).
    velocity_window_s: float = 0.04
    #: Samples slower than this are dropped from the direction (m/s; rad/s for rotation).
    min_speed: float = 0.0015
    min_angular_speed: float = np.deg2rad(1.0)
    #: Sector samples: one per segment of ``subsample_travel`` (m) of net travel, or of
    #: ``subsample_max_s`` (s) when slower (every ~1 mm or ~50 ms).
    subsample_travel: float = 0.001
    subsample_max_s: float = 0.25
    #: Below this force (N) / torque (N m) a sample is free space: a cone about its motion.
    free_force: float = 2.5
    free_torque: float = 0.15
    free_cone_deg: float = 7.5
    #: A force within this angle of the motion gives no sector (degenerate wedge): a cone.
    aligned_deg: float = 3.0
    #: The soft margin's fraction (the slack formulation, ``C = 1/nu``; :func:`soft_margin`):
    #: the direction's score is the mean margin of its worst ``soft_nu`` of constraints (by
    #: travel), not the hard worst case: in the scripted teacher's demonstrations a few
    #: segments violate every direction by 20-45 deg, and a hard worst case (even with the
    #: most-violated 2 % trimmed) lets them alone set v_d, 3-9 deg from tool z. 0.1-0.3 give
    #: the same v_d on those demonstrations (0.2-1.9 deg from z).
    soft_nu: float = 0.2
    #: Directions this close (deg) to the best score are ties, broken toward the teacher's
    #: intent (:func:`intent_direction`): the jitter a hand-guided demonstration puts on the
    #: sectors' edges. On ten of the scripted teacher's demonstrations 1, 3 and 5 deg all
    #: give v_d within 3 deg of tool z.
    tie_tolerance_deg: float = 3.0
    #: "Quiet" segments, where the wrench is at its level with nothing touching, show the
    #: teacher's intent undeflected (:func:`intent_direction`). That level is measured on the
    #: recording itself: ``quiet_factor`` times the 99th percentile of the force over its first
    #: ``quiet_window_s`` (a demonstration starts away from the workpiece, as the cell's
    #: teacher's does after its standoff), at least ``quiet_floor`` (N, a few times a 6-axis
    #: F/T's noise of 0.02-0.05 N) and at most ``free_force``. Measured on the cell: the F/T
    #: reads 0.02-0.03 N there (level 0.1 N), the controller's estimate 0.8-1.9 N (its inertia
    #: and lag: level 2.5 N). Between that level and ``free_force`` the peg already slides on
    #: the chamfer under 0.3-2 N: its motion there is 20-30 deg off its intent.
    quiet_window_s: float = 1.0
    quiet_factor: float = 3.0
    quiet_floor: float = 0.1
    #: Rate of the increments for PCA and BIC (Hz): nearly independent samples.
    pca_rate_hz: float = 10.0
    #: The poses are low-passed at this fraction of that rate's Nyquist frequency first.
    anti_alias: float = 0.8
    #: A compliant axis must also have travelled this far (m / rad) (BIC over-selects).
    min_travel: float = 0.0005
    min_rotation_travel: float = np.deg2rad(0.5)
    #: A desired rotation needs at least this net rotation (rad) and positive work.
    rotation_active: float = np.deg2rad(3.0)
    #: Fewer contact samples than this: "no contact".
    min_contact_samples: int = 5
    #: A compliant axis must have travelled more than this many ``sigma_n * sqrt(N)``: a
    #: stiff axis's increments, a random walk of N steps of sigma_n, reach a range of 1.6 of
    #: those on average and 2.5 in 95 % of cases (the range of a Brownian motion).
    noise_travel_factor: float = 2.5
    #: An axis after the first must also have travelled this share of the first's: in contact
    #: a stiff axis moves along with the compliant one (the arm's and the contact's
    #: cross-coupling, and the hand's yield to the small side forces that come with it). On
    #: twenty of the scripted teacher's demonstrations at each of 4, 6 and 8 deg the second
    #: translation axis travels up to 16 % of the first (0.1-1.3 mm of 1.8-10 mm), the second
    #: rotation axis up to 10 % (to 0.8 of 7-9 deg), and the noise check alone would keep 4 of
    #: those 60 translation axes and 2 rotation axes; the share needed is set above that with a
    #: margin. The price: a
    #: genuinely compliant second axis that moved less than a quarter of the first is not
    #: learned.
    min_travel_share: float = 0.25
    #: Warn (and the learner service does not push) when the next-best BIC model is less
    #: than this worse than the chosen one: on Kass and Raftery's scale (J. Am. Stat. Assoc.
    #: 1995) a BIC difference below 2 is "not worth more than a bare mention". The scripted
    #: teacher's demonstrations give 7.0-13.3 (translation), 11.2-12.5 (rotation).
    warn_bic_gap: float = 2.0
    #: Noise floor of the stiff-axis model (m, rad per increment).
    noise_floor: float = 1e-6


@dataclass(frozen=True)
class Prepared:
    """Filtered demonstration at the control rate, in the tool frame."""

    t: np.ndarray
    pos: np.ndarray  # filtered, base frame
    rot: np.ndarray  # filtered, base frame
    w: np.ndarray  # angular velocity, tool frame (rad/s)
    force: np.ndarray  # environment force, tool frame (N)
    torque: np.ndarray  # environment torque about the CoC, tool frame (N m)


def _lowpass(x: np.ndarray, fs: float, cutoff: float) -> np.ndarray:
    if cutoff >= 0.45 * fs or len(x) < 16:
        return x.copy()
    b, a = butter(2, cutoff / (fs / 2))
    return filtfilt(b, a, x, axis=0, padlen=min(len(x) - 1, 3 * max(len(a), len(b))))


def preprocess(s: Samples, cfg: LearnerSettings = LearnerSettings()) -> Prepared:
    """Low-pass filter, then the angular velocity by central differences, in the tool frame."""
    fs = 1.0 / float(np.median(np.diff(s.t)))
    pos = _lowpass(s.pos, fs, cfg.cutoff_hz)
    rv0 = Rotation.from_matrix(s.rot[0])
    rel = (rv0.inv() * Rotation.from_matrix(s.rot)).as_rotvec()  # small: safe to filter
    rot = (rv0 * Rotation.from_rotvec(_lowpass(rel, fs, cfg.cutoff_hz))).as_matrix()
    wrench = _lowpass(s.wrench, fs, cfg.cutoff_hz)
    h = max(1, int(round(cfg.velocity_window_s * fs / 2)))
    n = len(s.t)
    lo, hi = np.clip(np.arange(n) - h, 0, n - 1), np.clip(np.arange(n) + h, 0, n - 1)
    dt = (s.t[hi] - s.t[lo])[:, None]
    w = (Rotation.from_matrix(rot[lo]).inv() * Rotation.from_matrix(rot[hi])).as_rotvec() / dt
    return Prepared(s.t, pos, rot, w, wrench[:, :3], wrench[:, 3:])


def _segments(p: Prepared, cfg: LearnerSettings) -> tuple[np.ndarray, np.ndarray]:
    """Start and end indices of consecutive segments, each ending once the tool is
    ``subsample_travel`` from where the segment began or ``subsample_max_s`` has passed.

    Motion directions are taken over a segment, not from one velocity sample: at a slow
    moment of a hand-guided demonstration, tremor swings the instantaneous velocity by tens of
    degrees, while over 1 mm of travel it moves the direction by a degree or two."""
    starts, ends, a = [], [], 0
    for i in range(1, len(p.t)):
        if (np.linalg.norm(p.pos[i] - p.pos[a]) >= cfg.subsample_travel
                or p.t[i] - p.t[a] >= cfg.subsample_max_s):
            starts.append(a)
            ends.append(i)
            a = i
    return np.array(starts, dtype=int), np.array(ends, dtype=int)


def _segment_means(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    c = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)])
    return (c[b] - c[a]) / (b - a)[:, None]


def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


@dataclass(frozen=True)
class Sector:
    """Constraints on a direction ``u`` from sliding samples: half-spaces ``g . u >= 0`` (one
    per row of ``planes``) and cones ``angle(u, axis) <= cone`` (free space)."""

    planes: np.ndarray  # (P, 3)
    cone_axes: np.ndarray  # (C, 3)
    cone: float  # rad
    #: Unit direction ties are broken toward: the teacher's intent (see :func:`learn`).
    tie_toward: np.ndarray
    #: Weight of every constraint (planes, then cones): the travel of its segment (m or rad).
    weights: np.ndarray
    counts: dict = field(default_factory=dict)
    mu_hat: float | None = None

    def margins(self, u: np.ndarray) -> np.ndarray:
        """Signed angular margin (rad) of every constraint at unit directions ``u`` (M, 3):
        (P + C, M)."""
        half = np.arcsin(np.clip(self.planes @ u.T, -1.0, 1.0))
        cones = self.cone - np.arccos(np.clip(self.cone_axes @ u.T, -1.0, 1.0))
        return np.concatenate([half, cones], axis=0)

    @property
    def size(self) -> int:
        return len(self.planes) + len(self.cone_axes)


def sector_constraints(motion: np.ndarray, env: np.ndarray, free_below: float,
                       cfg: LearnerSettings = LearnerSettings(),
                       durations: np.ndarray | None = None,
                       tie_toward: np.ndarray | None = None) -> Sector:
    """The friction sectors (paper section III-B) for samples of motion (velocities, (N, 3))
    and environment force (or torque) on the tool (N, 3), both in the tool frame.

    Per contact sample, with ``v`` the unit motion and ``f = -F/|F|`` the applied force, the
    wedge ``{a v + b f + c n}`` (a, b >= 0, ``n`` = v x f free: a compliant axis absorbs it) is
    the two half-spaces ``g1 = unit(f - (f.v) v)`` and ``g2 = unit(v - (v.f) f)``. Samples with
    ``|F| < free_below`` are free space: a cone of ``free_cone_deg`` about the motion. A force
    within ``aligned_deg`` of the motion also gives a cone; an applied force that does negative
    work (``f . v < 0``) cannot have moved the tool and is skipped.

    Each constraint is weighted by its segment's travel (``|motion| * durations``; durations
    default to 1): a 0.3 mm twitch of the hand counts less than a millimetre of sliding.
    ``tie_toward`` (default: the net motion) is where :func:`chebyshev_direction` breaks
    ties."""
    durations = np.ones(len(motion)) if durations is None else np.asarray(durations, float)
    travel = np.linalg.norm(motion, axis=1) * durations
    v = _unit(motion)
    mag = np.linalg.norm(env, axis=1)
    free = mag < free_below
    f = -env[~free] / mag[~free, None]
    vc = v[~free]
    cos = np.einsum("ij,ij->i", f, vc)
    opposing = cos <= 0
    aligned = cos >= np.cos(np.deg2rad(cfg.aligned_deg))
    wedge = ~opposing & ~aligned
    fw, vw, cw = f[wedge], vc[wedge], cos[wedge, None]
    g1 = _unit(fw - cw * vw)
    g2 = _unit(vw - cw * fw)
    net = (motion * durations[:, None]).sum(axis=0) if tie_toward is None else tie_toward
    fc = env[~free][wedge]
    tw = travel[~free][wedge]
    along = np.einsum("ij,ij->i", fc, vw)
    normal = np.linalg.norm(fc - along[:, None] * vw, axis=1)
    mu = float(np.median(-along / np.maximum(normal, 1e-9))) if len(fc) else None
    return Sector(planes=np.concatenate([g1, g2]) if len(fw) else np.zeros((0, 3)),
                  cone_axes=np.concatenate([v[free], vc[aligned]]),
                  cone=np.deg2rad(cfg.free_cone_deg),
                  tie_toward=net / max(float(np.linalg.norm(net)), 1e-12),
                  weights=np.concatenate([tw, tw, travel[free], travel[~free][aligned]]),
                  counts={"free": int(free.sum()), "contact": int((~free).sum()),
                          "sector": int(wedge.sum()), "aligned": int(aligned.sum()),
                          "opposing": int(opposing.sum())},
                  mu_hat=mu)


def _fibonacci_sphere(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = np.pi * (1 + 5**0.5) * i
    r = np.sqrt(1 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def _tangent_grid(u: np.ndarray, radius: float, n: int) -> np.ndarray:
    a = np.cross(u, [1.0, 0, 0] if abs(u[0]) < 0.9 else [0, 1.0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(u, a)
    s = np.linspace(-radius, radius, n)
    da, db = np.meshgrid(s, s)
    return _unit(u + da.reshape(-1, 1) * a + db.reshape(-1, 1) * b)


def soft_margin(margins: np.ndarray, weights: np.ndarray, nu: float) -> np.ndarray:
    """The slack formulation ``max_m m - C sum_i w_i xi_i`` (``g_i u >= m - xi_i``,
    ``xi_i >= 0``) with ``C = 1/nu`` per unit of (normalised) weight, solved exactly for each
    direction: its value is the weighted mean of the lowest ``nu`` fraction of the margins (the
    conditional value at risk). ``margins`` (K, M) for M directions, ``weights`` (K,); returns
    (M,). ``nu -> 0`` is the hard worst case, ``nu = 1`` the mean margin. numpy, not a library:
    scipy's LP would solve one direction at a time; here the sphere is searched on a grid."""
    w = weights / weights.sum()
    order = np.argsort(margins, axis=0)
    m = np.take_along_axis(margins, order, axis=0)
    ws = w[order]
    before = np.cumsum(ws, axis=0) - ws
    take = np.clip(nu - before, 0.0, ws)
    return (m * take).sum(axis=0) / nu


def chebyshev_direction(sector: Sector, cfg: LearnerSettings = LearnerSettings()
                        ) -> tuple[np.ndarray, float, dict]:
    """The direction with the largest soft worst-case margin over the sector's constraints
    (:func:`soft_margin`, each constraint weighted by the travel of its segment), then, among
    the directions whose score is within ``tie_tolerance_deg`` of the best, the one closest to
    ``sector.tie_toward``.

    Returns ``(v_d, margin in rad, report)``; the margin is the soft margin at ``v_d``
    (positive: the sectors intersect even in their worst ``nu`` fraction); the report holds
    the hard worst margin, the best score, the tie set's angular radius about ``v_d`` (how far
    the sectors leave it free: the direction's uncertainty) and the angle to the tie-break
    reference.

    Why a soft margin: in the cell's demonstrations, a handful of segments (the hand's slow
    yield after a contact, a light touch of the chamfer below the contact threshold, the hand
    backing off) violate any direction by 20-45 deg; with the hard worst case they alone
    would decide v_d (3-9 deg from tool z). Why the tie-break toward the teacher's intent:
    see :func:`learn`. The sphere is searched on a 20 000-point Fibonacci grid
    (1.4 deg apart), then on a 0.3 deg grid within 9 deg of the best point."""
    if sector.size == 0:
        raise LearnError("no moving sample to learn a direction from")
    weights = sector.weights

    def score(u):
        return soft_margin(sector.margins(u), weights, cfg.soft_nu)

    grid = _fibonacci_sphere(20000)
    coarse = grid[np.argmax(score(grid))]
    local = np.concatenate([_tangent_grid(coarse, 0.16, 61), coarse[None]])
    scores = score(local)
    near = np.flatnonzero(scores >= scores.max() - np.deg2rad(cfg.tie_tolerance_deg))
    pick = near[np.argmax(local[near] @ sector.tie_toward)]
    v_d = local[pick]
    spread = np.arccos(np.clip(local[near] @ v_d, -1.0, 1.0))
    hard = float(sector.margins(v_d[None]).min())
    report = {"soft_margin_deg": float(np.rad2deg(scores[pick])),
              "best_soft_margin_deg": float(np.rad2deg(scores.max())),
              "worst_margin_deg": float(np.rad2deg(hard)),
              "tie_radius_deg": float(np.rad2deg(spread.max())),
              "tie_directions": int(len(near)),
              "to_tie_reference_deg": float(np.rad2deg(np.arccos(np.clip(
                  v_d @ sector.tie_toward, -1.0, 1.0))))}
    return v_d, float(scores[pick]), report


def _canonical(axis: np.ndarray) -> np.ndarray:
    return axis if axis[np.argmax(np.abs(axis))] > 0 else -axis


@dataclass(frozen=True)
class AxesFit:
    """PCA + BIC of increments outside the desired direction (paper section III-B)."""

    axes: list[list[float]]  # the compliant ones, unit, tool frame
    pca: list[list[float]]  # every principal axis, by descending eigenvalue
    eigenvalues: list[float]  # of S (length-weighted directions: m or rad)
    sigma_n: float
    sigma_source: str
    travel: list[float]  # range of the cumulative motion along each principal axis
    #: The travel a stiff axis's noise alone reaches over the same increments (m or rad).
    noise_travel: float
    increments: int  # in contact, the N of BIC
    bic_chosen: int  # k of the smallest BIC (before the travel check)
    #: BIC of the best model that gives other axes minus the chosen one's (how decided the
    #: result is; None if every model gives the same axes).
    bic_gap: float | None
    table: list[dict]  # one row per model M_k, the smallest BIC marked "chosen"


def _gaussian(axes: np.ndarray, mean: np.ndarray, var: np.ndarray, noise_var: float,
              template: PCA) -> PCA:
    """The probabilistic-PCA model of M_k as an sklearn ``PCA``: ``k = len(axes)`` compliant
    axes (rows), each with its own variance and the data's mean along it, and isotropic noise
    ``noise_var`` with mean 0 off them. sklearn's ``PCA.fit`` estimates the noise from the
    discarded eigenvalues of the same data, and centres every axis; the method's stiff-axis
    noise comes from free space and its mean is zero, which sklearn does not fit: the fitted
    ``template`` is given these parameters, and ``score_samples`` evaluates the Gaussian."""
    model = copy.copy(template)
    model.n_components_ = len(axes)
    model.components_ = np.asarray(axes, dtype=float).reshape(len(axes), template.n_features_in_)
    model.explained_variance_ = np.asarray(var, dtype=float)
    model.mean_ = np.asarray(mean, dtype=float)
    model.noise_variance_ = float(noise_var)
    return model


def _needed(travel: list[float], floor: float, noise_travel: float,
            cfg: LearnerSettings) -> list[float]:
    """The travel each principal axis needs to be compliant (see ``min_travel_share``)."""
    base = max(floor, noise_travel)
    return [base if i == 0 else max(base, cfg.min_travel_share * travel[0])
            for i in range(len(travel))]


def compliant_axes(increments: np.ndarray, free: np.ndarray, direction: np.ndarray | None,
                   min_travel: float, cfg: LearnerSettings = LearnerSettings(),
                   quiet: np.ndarray | None = None) -> AxesFit:
    """Which principal axes of the motion outside ``direction`` are compliant.

    ``increments`` (N, 3) are displacements (or rotation-vector increments) in the tool frame at
    ``pca_rate_hz``; ``free`` (N,) marks the free-space ones (the others are in contact);
    ``quiet`` (N,; default ``free``) the untouched ones, whose spread estimates the stiff-axis
    noise ``sigma_n`` (a light slide under ``free_force`` is no noise: a few increments of the
    peg dropping in after the release, 0.4-0.75 mm each, would make sigma_n 0.13 mm where the
    untouched motion's is 0.02 mm, and BIC would then choose no compliant axis though x
    travelled 8 mm). The motion is projected off ``direction`` (``None``: all of it),
    ``S = sum(|u| d d^T) / sum(|u|)`` with ``d = u/|u|`` (not centred; each increment's
    direction weighted by its length) over the increments in contact, and models M_k
    (the first k axes compliant, each ``N(mu_i, s_i^2)``; the rest ``N(0, sigma_n^2)``) are
    compared by
    ``BIC_k = p_k ln N - 2 ln L_k`` with ``p_k = 2k + (d-1) + ... + (d-k)`` (a mean and a
    spread per compliant axis, and the degrees of freedom of choosing k orthonormal
    directions in the d-dimensional space).

    An axis the smallest BIC selects must also have travelled (range of its cumulative motion)
    more than ``min_travel`` and more than ``noise_travel_factor * sigma_n * sqrt(N)``: the
    range a stiff axis's own increments reach as a random walk over the same N increments.
    With N of 40-80 and the free-space sigma_n of ~0.1 mm, BIC alone calls an axis compliant
    on a steady 0.5 mm wander (the hand's, in y), which a fixed 0.5 mm check (``min_travel``)
    lets through. An axis after the first also needs ``min_travel_share`` of
    the first's travel: a stiff axis moves with the compliant one in contact.

    Libraries: the principal axes are ``sklearn.decomposition.PCA`` of the rows
    ``+-u/sqrt(|u|)`` (symmetrised so that its centring changes nothing: their covariance is
    S); each model's log-likelihood is that PCA's probabilistic ``score_samples`` with the
    method's parameters (:func:`_gaussian`). numpy does the projection, the weighting and the
    travel."""
    if direction is None:
        proj, d = np.eye(3), 3
    else:
        proj, d = np.eye(3) - np.outer(direction, direction), 2
    u_all = increments @ proj.T
    quiet = free if quiet is None else quiet
    if quiet.sum() >= 20:
        sigma = float(np.sqrt(np.mean(np.sum(u_all[quiet] ** 2, axis=1)) / d))
        source = f"{int(quiet.sum())} untouched increments"
    else:
        sigma = None
        source = "the smallest principal axis (no free-space stretch)"
    # The axes come from the increments in contact: there the environment moved the tool where
    # it is compliant. Off v_d in free space the motion is the hand's own wander (and where it
    # grazes the chamfer, its centring), which sigma_n measures.
    u = u_all[~free] if (~free).sum() >= 3 else u_all
    n = len(u)
    if n < 3:
        raise LearnError(f"only {n} increments for PCA: the demonstration is too short")
    # The axes: each increment's direction, weighted by its length (not by its square, as in
    # mean(u u^T)): there the few largest increments, the first touch of the chamfer and the
    # wedge's release, carried ~2/3 of S in the cell's demonstrations and turned the axis by
    # 10-15 deg toward their own direction; by length, the steady drift in contact counts as
    # much as it travelled. How far the tool went along each axis is the likelihood's business.
    size = np.maximum(np.linalg.norm(u, axis=1), 1e-300)
    rows = u / np.sqrt(size)[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):  # a motionless axis: ratio 0/0
        pca = PCA(n_components=3).fit(np.concatenate([rows, -rows]))
    e = pca.components_[:d].T  # (3, d), descending
    w = pca.explained_variance_[:d] * (2 * n - 1) / (2 * n) * n / float(size.sum())
    if sigma is None:  # the smallest principal spread within the d-dimensional space
        sigma = float(np.sqrt(max(float(np.min(np.linalg.eigvalsh(u.T @ u / n)[-d:])), 0.0)))
    sigma = max(sigma, cfg.noise_floor)
    c = u @ e  # projections (N, d)
    travel = [float(np.ptp(np.concatenate([[0.0], np.cumsum(c[:, i])]))) for i in range(d)]
    noise_travel = cfg.noise_travel_factor * sigma * float(np.sqrt(n))
    table = []
    for k in range(d + 1):
        mu = c[:, :k].mean(axis=0)
        # a compliant axis carries at least the noise every axis has (sklearn's PPCA needs a
        # component's variance above the noise's)
        var = np.maximum(c[:, :k].var(axis=0), sigma**2 * (1 + 1e-6))
        model = _gaussian(e[:, :k].T, e[:, :k] @ mu, var, sigma**2, pca)
        log_l = float(model.score_samples(u).sum())
        p = 2 * k + sum(d - 1 - i for i in range(k))
        table.append({"k": k, "compliant": [_canonical(e[:, i]).round(6).tolist()
                                             for i in range(k)],
                      "log_likelihood": log_l, "params": p, "bic": p * np.log(n) - 2 * log_l})
    chosen = min(table, key=lambda r: r["bic"])["k"]
    for row in table:
        row["chosen"] = row["k"] == chosen
    need = _needed(travel, min_travel, noise_travel, cfg)
    kept = [i for i in range(d) if travel[i] >= need[i]]
    axes = [_canonical(e[:, i]).tolist() for i in range(chosen) if i in kept]
    # How decided the result is: the BIC margin over the best model that would have given
    # other axes (a model whose extra axes the travel check drops gives the same result).
    best = table[chosen]["bic"]
    others = [row["bic"] - best for row in table
              if [i for i in range(row["k"]) if i in kept] != [i for i in range(chosen)
                                                              if i in kept]]
    gap = float(min(others)) if others else None
    return AxesFit(axes=axes, pca=[_canonical(e[:, i]).tolist() for i in range(d)],
                   eigenvalues=w.tolist(), sigma_n=sigma, sigma_source=source, travel=travel,
                   noise_travel=noise_travel, increments=n, bic_chosen=chosen,
                   bic_gap=gap, table=table)


class Learned(LearnedSummary):
    """What a demonstration taught: the fields of ``cell learn --json``. What the learner
    service sends (:class:`~compliant_cell.protocol.LearnedSummary`: the direction, the axes,
    the speed, the method's tables, ``uncertainty`` from :func:`uncertainty` and ``warnings``,
    which a service does not push unless told to), and the rotation decision's own report."""

    rotation: dict

    def to_dict(self) -> dict:
        return self.model_dump()

    def summary(self) -> LearnedSummary:
        """What the learner service sends of it."""
        return LearnedSummary(**self.model_dump(exclude={"rotation"}))


def _increments(p: Prepared, cfg: LearnerSettings) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Translation and rotation increments at ``pca_rate_hz`` in the tool frame at the start of
    each, and the largest force (N) during each."""
    fs = 1.0 / float(np.median(np.diff(p.t)))
    step = max(1, int(round(fs / cfg.pca_rate_hz)))
    idx = np.arange(0, len(p.t), step)
    a, b = idx[:-1], idx[1:]
    # anti-aliasing before sampling at pca_rate_hz: tremor (8-12 Hz) would otherwise fold into
    # slow, axis-correlated motion that tilts the principal axes
    cutoff = cfg.anti_alias * cfg.pca_rate_hz / 2
    pos = _lowpass(p.pos, fs, cutoff)
    rv0 = Rotation.from_matrix(p.rot[0])
    rel = _lowpass((rv0.inv() * Rotation.from_matrix(p.rot)).as_rotvec(), fs, cutoff)
    rot = (rv0 * Rotation.from_rotvec(rel)).as_matrix()
    dx = np.einsum("nji,nj->ni", rot[a], pos[b] - pos[a])
    dr = (Rotation.from_matrix(rot[a]).inv() * Rotation.from_matrix(rot[b])).as_rotvec()
    peak = np.array([np.linalg.norm(p.force[i:j], axis=1).max()
                     for i, j in zip(a, b, strict=True)])
    return dx, dr, peak


@dataclass(frozen=True)
class _Segments:
    """Per segment: motion (velocity, tool frame), mean environment force/torque, duration."""

    v: np.ndarray
    force: np.ndarray
    w: np.ndarray
    torque: np.ndarray
    dt: np.ndarray


def _segment_data(p: Prepared, cfg: LearnerSettings) -> _Segments:
    a, b = _segments(p, cfg)
    dt = (p.t[b] - p.t[a])[:, None]
    v = np.einsum("nji,nj->ni", p.rot[a], p.pos[b] - p.pos[a]) / dt
    w = (Rotation.from_matrix(p.rot[a]).inv() * Rotation.from_matrix(p.rot[b])).as_rotvec() / dt
    return _Segments(v, _segment_means(p.force, a, b), w, _segment_means(p.torque, a, b),
                     dt[:, 0])


def intent_direction(motion: np.ndarray, env: np.ndarray, dt: np.ndarray,
                     free_below: float, quiet_below: float | None = None) -> np.ndarray | None:
    """Where the teacher meant to go, as far as it shows: the direction it moved where nothing
    touched the tool (``|env| < quiet_below``: nothing deflects it), each segment's unit motion
    weighted by its duration. If it never moved untouched (or ``quiet_below`` is None), a
    coarser rule: free-space motion (``|env| < free_below``) and, in contact, the direction it
    pushed (the applied force ``-F``: a hand yields sideways to the contact and keeps pushing
    along its intent). ``None`` if nothing moved.

    Why untouched motion first: in the cell the applied force in contact is 1.5-8.5 deg off
    tool z, always toward the chamfer's side (the contact's normal and the follower's stiff
    pull back toward the hand, which yields with a lag), and "free space" below 2.5 N holds the
    light slide down the chamfer (20-30 deg off z). On twenty of the scripted teacher's
    demonstrations the mix of both is 0.3-3.7 deg off z at 4 deg of initial error (enough to
    set v_d over 3 deg off), 0.1-2.6 deg at 6 and 8 deg; the untouched motion 0.4-2.0, 0.1-1.6
    and 0.1-1.7 deg."""
    mag = np.linalg.norm(env, axis=1)
    speed = np.maximum(np.linalg.norm(motion, axis=1), 1e-300)
    unit = motion / speed[:, None] * dt[:, None]
    if quiet_below is not None:
        quiet = mag < quiet_below
        total = unit[quiet].sum(axis=0)
        size = float(np.linalg.norm(total))
        if size > 0:
            return total / size
    free = mag < free_below
    total = unit[free].sum(axis=0) - ((env[~free] / mag[~free, None]) * dt[~free, None]).sum(axis=0)
    size = float(np.linalg.norm(total))
    return total / size if size > 0 else None


def quiet_level(samples: list[Samples], cfg: LearnerSettings = LearnerSettings()) -> float:
    """The force level (N) below which a segment is untouched: see ``quiet_window_s``."""
    level = 0.0
    for s in samples:
        first = s.t <= s.t[0] + cfg.quiet_window_s
        level = max(level, float(np.percentile(np.linalg.norm(s.wrench[first, :3], axis=1), 99)))
    return float(np.clip(cfg.quiet_factor * level, cfg.quiet_floor, cfg.free_force))


def learn(demos: Samples | list[Samples], cfg: LearnerSettings = LearnerSettings()) -> Learned:
    """Learn direction, rotation and compliant axes from one demonstration or several of the
    same task (their constraints and increments are pooled). Raises :class:`NoContact` if they
    never touched, :class:`LearnError` if they cannot be learned from."""
    demos = [demos] if isinstance(demos, Samples) else list(demos)
    if not demos:
        raise LearnError("no demonstration given")
    preps = [preprocess(s, cfg) for s in demos]
    segs = [_segment_data(p, cfg) for p in preps]
    v = np.concatenate([g.v for g in segs])
    force = np.concatenate([g.force for g in segs])
    dt = np.concatenate([g.dt for g in segs])
    moving = np.linalg.norm(v, axis=1) >= cfg.min_speed
    if moving.sum() < 3:
        raise LearnError(f"the tool hardly moved: {int(moving.sum())} segments faster than "
                         f"{cfg.min_speed * 1000:g} mm/s")
    peak = max(float(np.linalg.norm(p.force, axis=1).max()) for p in preps)
    contact = int((np.linalg.norm(force[moving], axis=1) >= cfg.free_force).sum())
    if contact < cfg.min_contact_samples:
        raise NoContact(f"no contact: the peak environment force is {peak:.2f} N and only "
                        f"{contact} moving segments reach {cfg.free_force:g} N (need "
                        f"{cfg.min_contact_samples}); a demonstration in free space shows a "
                        f"direction but no compliant axes")
    # Ties go toward the teacher's intent (its untouched motion, :func:`intent_direction`),
    # not the net motion: the net motion holds what compliance absorbs (the wrist's swing in x
    # as the peg turns into line: 0.7-3.7 deg of it in the scripted teacher's demonstrations),
    # and a tie-break toward it puts that error into v_d and from there, through the travel
    # along v_d, into a second translation axis. See :func:`intent_direction`.
    quiet = quiet_level(demos, cfg)
    toward = intent_direction(v[moving], force[moving], dt[moving], cfg.free_force, quiet)
    sector = sector_constraints(v[moving], force[moving], cfg.free_force, cfg, dt[moving],
                                toward)
    v_d, margin, direction_report = chebyshev_direction(sector, cfg)
    direction_report["quiet_force_n"] = quiet

    # Rotation (learned separately, paper section III-B): active only for a real rotation the
    # robot drove.
    net = [Rotation.from_matrix(p.rot[0].T @ p.rot[-1]).as_rotvec() for p in preps]
    work = sum(float(np.sum(np.einsum("ij,ij->i", -p.torque, p.w) * np.gradient(p.t)))
               for p in preps)
    net_deg = max(float(np.rad2deg(np.linalg.norm(r))) for r in net)
    # the work the wrench's doubt could account for (0 for a measured wrench)
    doubt = sum(abs(float(np.sum(np.einsum("ij,ij->i", -_lowpass(s.doubt[:, 3:], 1.0 / float(
        np.median(np.diff(s.t))), cfg.cutoff_hz), p.w) * np.gradient(p.t))))
        for s, p in zip(demos, preps, strict=True) if s.doubt is not None)
    rotation = {"net_deg": net_deg, "work_j": work, "doubt_j": doubt, "active": False,
                "margin_deg": None}
    w_d = None
    if np.deg2rad(net_deg) >= cfg.rotation_active and work > doubt:
        w = np.concatenate([g.w for g in segs])
        torque = np.concatenate([g.torque for g in segs])
        spin = np.linalg.norm(w, axis=1) >= cfg.min_angular_speed
        if spin.sum() >= 3:
            rsec = sector_constraints(w[spin], torque[spin], cfg.free_torque, cfg, dt[spin],
                                      intent_direction(w[spin], torque[spin], dt[spin],
                                                       cfg.free_torque))
            w_d, rmargin, _ = chebyshev_direction(rsec, cfg)
            rotation.update(active=True, margin_deg=float(np.rad2deg(rmargin)))
    inc = [_increments(p, cfg) for p in preps]
    dx = np.concatenate([i[0] for i in inc])
    dr = np.concatenate([i[1] for i in inc])
    strongest = np.concatenate([i[2] for i in inc])
    free, untouched = strongest < cfg.free_force, strongest < quiet
    trans = compliant_axes(dx, free, v_d, cfg.min_travel, cfg, untouched)
    rot = compliant_axes(dr, free, w_d, cfg.min_rotation_travel, cfg, untouched)
    along = v[moving] @ v_d
    forward = along[along > 0]
    travel = float(np.mean([np.sum(i[0] @ v_d) for i in inc]))
    report = {
        "demonstrations": len(demos),
        "samples": {"control": int(sum(len(p.t) for p in preps)), "segments": len(v),
                    "moving": int(moving.sum()),
                    "duration_s": float(sum(p.t[-1] - p.t[0] for p in preps)),
                    **sector.counts},
        "direction": direction_report,
        "peak_force_n": peak,
        "mu_hat": sector.mu_hat,
        "sigma_n": {"translation_m": trans.sigma_n, "rotation_rad": rot.sigma_n,
                    "source": trans.sigma_source},
        "pca": {name: {"axes": fit.pca, "eigenvalues": fit.eigenvalues, "travel": fit.travel,
                       "noise_travel": fit.noise_travel, "increments": fit.increments,
                       "bic_chosen": fit.bic_chosen, "bic_gap": fit.bic_gap}
                for name, fit in (("translation", trans), ("rotation", rot))},
        "settings": asdict(cfg),
    }
    unc = uncertainty(direction_report, trans, rot, cfg)
    warnings = judge(unc, trans, rot, w_d is not None, cfg)
    return Learned(
        direction=v_d.tolist(),
        rotation_direction=None if w_d is None else w_d.tolist(),
        compliant_translation=trans.axes, compliant_rotation=rot.axes,
        speed_mps=float(np.median(forward)) if len(forward) else 0.0,
        travel_m=travel, margin_deg=float(np.rad2deg(margin)), rotation=rotation,
        bic={"translation": trans.table, "rotation": rot.table}, report=report,
        uncertainty=unc, warnings=warnings)


def uncertainty(direction: dict, trans: AxesFit, rot: AxesFit,
                cfg: LearnerSettings = LearnerSettings()) -> dict:
    """How sure each decision is: the direction's soft margin and the radius of the set of
    directions the sectors cannot tell from it (deg); per axis decision, the BIC difference of
    the next-best model (Kass and Raftery's scale: below 2 barely worth a mention, above 10
    very strong) and each principal axis's travel over what the travel check needs."""
    def axes(fit: AxesFit, floor: float) -> dict:
        need = _needed(fit.travel, floor, fit.noise_travel, cfg)
        return {"bic_gap": fit.bic_gap, "bic_k": fit.bic_chosen,
                "compliant": len(fit.axes),
                "travel_over_needed": [float(t / n) for t, n in zip(fit.travel, need,
                                                                    strict=True)]}

    return {"direction": {k: direction[k] for k in ("soft_margin_deg", "tie_radius_deg",
                                                    "to_tie_reference_deg")},
            "translation": axes(trans, cfg.min_travel),
            "rotation": axes(rot, cfg.min_rotation_travel)}


def judge(unc: dict, trans: AxesFit, rot: AxesFit, desired_rotation: bool,
          cfg: LearnerSettings = LearnerSettings()) -> list[str]:
    """The reasons a result is not determined well enough to use (empty: it is). The tie set's
    radius is reported, not judged: the local search reaches 13 deg at most."""
    out = []
    for name, fit in (("translation", trans), ("rotation", rot)):
        u = unc[name]
        unit, scale = ("mm", 1e3) if name == "translation" else ("deg", np.rad2deg(1.0))
        # No compliant rotation is a result (nothing turned the tool: an aligned peg); no
        # compliant translation is not: the sliding the sectors and PCA learn from never
        # happened, and the stiff answer is a default, not something learned.
        if not fit.axes and name == "translation":
            out.append(f"no compliant {name} axis: nothing moved the tool aside more than a "
                       f"stiff axis's noise reaches ({max(fit.noise_travel, 0) * scale:.2f} "
                       f"{unit}); a demonstration that never slid in contact does not show which "
                       f"axes must give")
        if u["bic_gap"] is not None and u["bic_gap"] < cfg.warn_bic_gap:
            out.append(f"the {name} axes' BIC decision is weak: the next-best model is only "
                       f"{u['bic_gap']:.1f} worse (below {cfg.warn_bic_gap:g})")
    if desired_rotation:
        out.append("a desired rotation was learned, which the controllers cannot follow (no "
                   "rotation feed-forward)")
    return out
