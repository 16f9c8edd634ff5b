"""ISO 8608 random roads by harmonic superposition, the standard's displacement PSD, and
the road's FFT table.

`IsoRoad` evaluates the exact sum of its sinusoids in numpy (``__call__``, ``profile``):
that sum is the road's definition and the reference the table is checked against. Every
run, single or batch, evaluates instead the road's table (`iso_table`: the sum on a fine
distance grid by an inverse FFT, exact to rounding, with its exact slope, and cubic
Hermite interpolation between the nodes), a compiled row of
`qcar_mj.inputs.road_kernel` (``KIND_ISO_TABLE``) read by the same `evaluate` in the
MuJoCo callbacks, the single-run driver and the batch engine.

The table's error bound. On a node interval of width h the cubic Hermite interpolant p
of z (values and slopes exact at both nodes) has

    |z - p| <= h⁴ / 384 · max|z⁗|,    |z' - p'| <= h³ / 24 · max|z⁗|.

The first is the Hermite remainder z⁗(ξ)/4! (x - a)²(x - b)² at its largest, s = 1/2.
The second: e = z - p vanishes at a and b, so (Rolle) e' vanishes at a, b and some c
between them; e' is then the remainder of interpolating e' at three points,
e⁗(η)/3! (x - a)(x - c)(x - b) with e⁗ = z⁗, and |(x - a)(x - c)(x - b)| <= h · h²/4.
(Birkhoff and Priver, J. Math. Phys. 46, 1967, give the optimal constant √3/216 for the
slope; we use the cruder one we derived.) For the sum of sinusoids
z(x) = Σ A_i cos(2π n_i x + φ_i), |z⁗| <= M4 = Σ A_i (2π n_i)⁴ (`iso_fourth_derivative_bound`).
The grid spacing is chosen from the first bound for `ISO_TABLE_TOLERANCE_M`
(`iso_table_spacing_m`), so the interpolation error is below that everywhere in the
table's span; rounding (the FFT, the carrier, the interpolation's arithmetic: about
1e-14 m, measured in the tests) uses the rest of the 1e-10 m budget. In time, at speed V,
ż_r is V p'(V t), the exact derivative of the interpolated height, within
V h³ / 24 · M4 of the sum's; a fade-in W(t) multiplies both (|W| <= 1, |W'| <= 1.875 / T_f).
Outside the table's span `evaluate` returns NaN (never an extrapolation).
"""

from __future__ import annotations

import dataclasses
import math
import types
from collections.abc import Mapping
from typing import ClassVar

import numpy as np
import numpy.typing as npt

from qcar_mj.checks import nonnegative, positive
from qcar_mj.errors import InputError
from qcar_mj.inputs.road_kernel import KIND_ISO_TABLE, RoadRow, smootherstep, smootherstep_times
from qcar_mj.inputs.roads import TWO_PI, Road, as_times, check_road_ranges, set_derived

__all__ = [
    "ISO8608_CLASS_G_D_N0_M3",
    "ISO8608_N0_CYCLES_PER_M",
    "ISO8608_WAVINESS",
    "ISO_TABLE_MARGIN_NODES",
    "ISO_TABLE_MAX_NODES",
    "ISO_TABLE_MAX_SPACING_M",
    "ISO_TABLE_TOLERANCE_M",
    "IsoRoad",
    "iso8608_band_rms_m",
    "iso8608_displacement_psd_m3",
    "iso_fourth_derivative_bound",
    "iso_table",
    "iso_table_error_bound",
    "iso_table_spacing_m",
]

#: ISO 8608 reference spatial frequency n0 (cycles/m).
ISO8608_N0_CYCLES_PER_M = 0.1
#: ISO 8608 waviness w of the fitted displacement PSD G_d(n) = G_d(n0) (n / n0)^(-w).
ISO8608_WAVINESS = 2.0
#: ISO 8608 road classes A … H (ISO 8608:2016, classification of road roughness): the
#: geometric mean of the class's range of G_d(n0), in m³ (= m² per cycle/m). Each class is
#: 4× the previous one (a factor 2 in RMS height). Read-only.
ISO8608_CLASS_G_D_N0_M3: Mapping[str, float] = types.MappingProxyType(
    {
        "A": 16e-6,
        "B": 64e-6,
        "C": 256e-6,
        "D": 1024e-6,
        "E": 4096e-6,
        "F": 16384e-6,
        "G": 65536e-6,
        "H": 262144e-6,
    }
)
#: Default synthesis band (cycles/m): wavelengths from about 91 m down to about 0.35 m,
#: the band commonly used when synthesising ISO 8608 roads.
ISO8608_DEFAULT_N_MIN_CYCLES_PER_M = 0.011
ISO8608_DEFAULT_N_MAX_CYCLES_PER_M = 2.83
#: Default number of sinusoids. With equal bins on the default band the midpoint rule
#: underestimates the band variance by about Δn² / (12 n_min²): 0.55 % (0.27 % in RMS);
#: the scalar call costs about 18 µs (cost ∝ n_components).
ISO8608_DEFAULT_N_COMPONENTS = 1000
#: The most sinusoids accepted: about 2 ms per evaluation, a 5 s run of ≈ 40 s.
ISO8608_MAX_N_COMPONENTS = 100_000

#: Elements per block when the vectorised ISO profile is evaluated (bounds the memory of
#: the (n_times, n_components) phase matrix to a few MB).
_ISO_BLOCK_ELEMENTS = 1 << 19



def iso8608_displacement_psd_m3(road_class: str, n_cycles_per_m: npt.ArrayLike) -> np.ndarray:
    """ISO 8608 displacement PSD G_d(n) = G_d(n0) (n / n0)^(-2), in m³ (m² per cycle/m).

    Parameters
    ----------
      road_class: "A" … "H"; G_d(n0) is the geometric mean of the class.
      n_cycles_per_m: spatial frequencies n (cycles/m), > 0, any shape.

    Returns
    -------
    np.ndarray
      G_d(n) with the shape of ``n_cycles_per_m``.
    """
    g0 = _iso_class_g0("iso8608_displacement_psd_m3", road_class)
    n = np.asarray(n_cycles_per_m, dtype=float)
    return g0 * (n / ISO8608_N0_CYCLES_PER_M) ** (-ISO8608_WAVINESS)


def iso8608_band_rms_m(
    road_class: str,
    n_min_cycles_per_m: float = ISO8608_DEFAULT_N_MIN_CYCLES_PER_M,
    n_max_cycles_per_m: float = ISO8608_DEFAULT_N_MAX_CYCLES_PER_M,
) -> float:
    """Analytic RMS height (m) of an ISO 8608 road of ``road_class`` in [n_min, n_max].

    sqrt(∫ G_d(n) dn) over the band; for waviness w = 2 this is
    sqrt(G_d(n0) n0² (1/n_min - 1/n_max)).
    """
    owner = "iso8608_band_rms_m"
    g0 = _iso_class_g0(owner, road_class)
    n_min, n_max = _check_band(owner, n_min_cycles_per_m, n_max_cycles_per_m)
    n0 = ISO8608_N0_CYCLES_PER_M
    return math.sqrt(g0 * n0 * n0 * (1.0 / n_min - 1.0 / n_max))


def _iso_class_g0(owner: str, road_class: str) -> float:
    if not isinstance(road_class, str) or road_class not in ISO8608_CLASS_G_D_N0_M3:
        raise InputError(
            f"{owner}: road_class must be one of "
            f"{', '.join(repr(c) for c in ISO8608_CLASS_G_D_N0_M3)}, got {road_class!r}"
        )
    return ISO8608_CLASS_G_D_N0_M3[road_class]


def _check_band(owner: str, n_min: float, n_max: float) -> tuple[float, float]:
    n_min = positive(owner, "n_min_cycles_per_m", n_min)
    n_max = positive(owner, "n_max_cycles_per_m", n_max)
    if n_min >= n_max:
        raise InputError(
            f"{owner}: n_min_cycles_per_m ({n_min!r}) must be < n_max_cycles_per_m ({n_max!r})"
        )
    return n_min, n_max


@dataclasses.dataclass(frozen=True)
class IsoRoad(Road):
    """An ISO 8608 random road of class A … H by harmonic superposition (sum of sinusoids).

    PSD convention: one-sided displacement PSD in spatial frequency n (cycles/m),
    G_d(n) = G_d(n0) (n / n0)^(-w) with n0 = 0.1 cycle/m, waviness w = 2, and G_d(n0) the
    geometric mean of the class: A 16e-6, B 64e-6, C 256e-6, D 1024e-6, E 4096e-6,
    F 16384e-6, G 65536e-6, H 262144e-6 m³ (×4 per class, ×2 in RMS height).

    Synthesis over the band [n_min, n_max] (default 0.011 … 2.83 cycles/m, wavelengths
    ≈ 91 m … 0.35 m): N equal bins of width Δn = (n_max - n_min) / N, component i at the
    bin centre n_i = n_min + (i + 1/2) Δn with amplitude A_i = sqrt(2 G_d(n_i) Δn) and
    phase φ_i, the phases being ``numpy.random.default_rng(seed).uniform(0, 2π, N)``. In
    time at speed V, with fade-in weight W(t) (1 if ``fade_in_s`` = 0),

        z_r(t) = W(t) Σ A_i cos(2π n_i V t + φ_i),   ż_r(t) its exact derivative.

    The variance Σ A_i² / 2 is the midpoint rule for ∫ G_d dn over the band, which it
    underestimates by about Δn² / (12 n_min²) (0.55 % for the defaults).

    Fade-in: with ``fade_in_s`` = T_f > 0, W(t) = 0 for t <= 0, the smootherstep
    10s³ - 15s⁴ + 6s⁵ of s = t / T_f for 0 < t < T_f, and 1 after, so the vehicle starts on
    a flat road and z_r is C2; the breakpoints are 0 and T_f. Without fade-in the road is
    smooth and has no breakpoints.

    Attributes
    ----------
      road_class: "A" … "H".
      speed_m_per_s: vehicle speed V (m/s), > 0.
      seed: seed (int >= 0) of ``numpy.random.default_rng`` for the phases.
      n_min_cycles_per_m, n_max_cycles_per_m: band (cycles/m), 0 < n_min < n_max.
      n_components: number of sinusoids N (int >= 1).
      fade_in_s: fade-in time T_f (s), >= 0.
    """

    road_class: str
    speed_m_per_s: float
    seed: int
    n_min_cycles_per_m: float = ISO8608_DEFAULT_N_MIN_CYCLES_PER_M
    n_max_cycles_per_m: float = ISO8608_DEFAULT_N_MAX_CYCLES_PER_M
    n_components: int = ISO8608_DEFAULT_N_COMPONENTS
    fade_in_s: float = 0.0
    _n_cycles_per_m: np.ndarray = dataclasses.field(init=False, repr=False, compare=False)
    _amplitude_m: np.ndarray = dataclasses.field(init=False, repr=False, compare=False)
    _phase_rad: np.ndarray = dataclasses.field(init=False, repr=False, compare=False)
    _omega_rad_per_s: np.ndarray = dataclasses.field(init=False, repr=False, compare=False)
    _minus_amp_omega: np.ndarray = dataclasses.field(init=False, repr=False, compare=False)

    type_name: ClassVar[str] = "iso8608"

    def __post_init__(self) -> None:
        owner = type(self).__name__
        g0 = _iso_class_g0(owner, self.road_class)
        set_derived(self, "speed_m_per_s", positive(owner, "speed_m_per_s", self.speed_m_per_s))
        for name in ("seed", "n_components"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer):
                raise InputError(f"{owner}: {name} must be an integer, got {value!r}")
            set_derived(self, name, int(value))
        if self.seed < 0:
            raise InputError(f"{owner}: seed must be >= 0, got {self.seed!r}")
        if not 1 <= self.n_components <= ISO8608_MAX_N_COMPONENTS:
            raise InputError(
                f"{owner}: n_components must be in 1 .. {ISO8608_MAX_N_COMPONENTS}, got "
                f"{self.n_components!r} (each evaluation costs ∝ n_components)"
            )
        n_min, n_max = _check_band(owner, self.n_min_cycles_per_m, self.n_max_cycles_per_m)
        set_derived(self, "n_min_cycles_per_m", n_min)
        set_derived(self, "n_max_cycles_per_m", n_max)
        set_derived(self, "fade_in_s", nonnegative(owner, "fade_in_s", self.fade_in_s))
        check_road_ranges(
            self, ("speed_m_per_s", "n_min_cycles_per_m", "n_max_cycles_per_m", "fade_in_s")
        )

        dn = (n_max - n_min) / self.n_components
        n_i = n_min + (np.arange(self.n_components) + 0.5) * dn
        g_i = g0 * (n_i / ISO8608_N0_CYCLES_PER_M) ** (-ISO8608_WAVINESS)
        amp = np.sqrt(2.0 * g_i * dn)
        phase = np.random.default_rng(self.seed).uniform(0.0, TWO_PI, self.n_components)
        omega = TWO_PI * n_i * self.speed_m_per_s
        for name, arr in (
            ("_n_cycles_per_m", n_i),
            ("_amplitude_m", amp),
            ("_phase_rad", phase),
            ("_omega_rad_per_s", omega),
            ("_minus_amp_omega", -amp * omega),
        ):
            arr.setflags(write=False)
            set_derived(self, name, arr)

    @property
    def spatial_frequencies_cycles_per_m(self) -> np.ndarray:
        """Component spatial frequencies n_i (cycles/m), shape (N,), read-only."""
        return self._n_cycles_per_m

    @property
    def amplitudes_m(self) -> np.ndarray:
        """Component amplitudes A_i (m), shape (N,), read-only."""
        return self._amplitude_m

    @property
    def phases_rad(self) -> np.ndarray:
        """Component phases φ_i (rad), shape (N,), read-only."""
        return self._phase_rad

    def rms_height_m(self) -> float:
        """Exact RMS height (m) of the synthesised stationary road, sqrt(Σ A_i² / 2).

        Ignores the fade-in (it is the RMS of the road after it).
        """
        return math.sqrt(0.5 * float(np.dot(self._amplitude_m, self._amplitude_m)))

    @property
    def breakpoints_s(self) -> tuple[float, ...]:
        if self.fade_in_s > 0.0:
            return (0.0, self.fade_in_s)
        return ()

    def __call__(self, t_s: float) -> tuple[float, float]:
        fade = self.fade_in_s
        if fade > 0.0 and t_s <= 0.0:
            return 0.0, 0.0
        arg = self._omega_rad_per_s * t_s + self._phase_rad
        z = float(np.dot(self._amplitude_m, np.cos(arg)))
        zd = float(np.dot(self._minus_amp_omega, np.sin(arg)))
        if fade > 0.0 and t_s < fade:
            w, dw_ds = smootherstep(t_s / fade)
            return w * z, dw_ds / fade * z + w * zd
        return z, zd

    def profile(self, t_s: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        t = as_times(t_s)
        flat = t.reshape(-1)
        z = np.empty_like(flat)
        zd = np.empty_like(flat)
        block = max(1, _ISO_BLOCK_ELEMENTS // self.n_components)
        for start in range(0, flat.size, block):
            tb = flat[start : start + block]
            arg = np.multiply.outer(tb, self._omega_rad_per_s) + self._phase_rad
            z[start : start + block] = np.cos(arg) @ self._amplitude_m
            zd[start : start + block] = np.sin(arg) @ self._minus_amp_omega
        if self.fade_in_s > 0.0:
            s = np.clip(flat / self.fade_in_s, 0.0, 1.0)
            w, dw_ds = np.empty_like(s), np.empty_like(s)
            smootherstep_times(s, w, dw_ds)
            z, zd = w * z, dw_ds / self.fade_in_s * z + w * zd
        return z.reshape(t.shape), zd.reshape(t.shape)

    def compiled_row(self, time_range_s: tuple[float, float]) -> RoadRow | None:
        """The FFT table of `iso_table` over the distance driven in ``time_range_s`` (s)
        (module docstring: within `ISO_TABLE_TOLERANCE_M` of the sum); None (the exact
        sum, evaluated in Python) for a road whose table would exceed `ISO_TABLE_MAX_NODES`
        nodes (a band far above the default's or a very long run)."""
        t_lo, t_hi = time_range_s
        v = self.speed_m_per_s
        x_lo, x_hi = min(0.0, v * t_lo), max(0.0, v * t_hi)
        size, dx = _iso_grid(self)
        if size > ISO_TABLE_MAX_NODES or (x_hi - x_lo) / dx > ISO_TABLE_MAX_NODES:
            return None
        first, dx, nodes = iso_table(self, x_lo, x_hi)
        return RoadRow(KIND_ISO_TABLE, (v, self.fade_in_s, float(first), dx), nodes,
                       nodes.shape[1])  # fmt: skip


# ------------------------------------------------------------------ the FFT table

#: The ISO table's largest node spacing (m): our choice, a 5 mm grid (the spacing of a
#: road whose error bound allows a coarser one).
ISO_TABLE_MAX_SPACING_M = 0.005
#: The interpolation error (m) the ISO table's spacing is chosen for (module docstring):
#: our choice, half of the 1e-10 m the table must keep to, the rest left to rounding.
ISO_TABLE_TOLERANCE_M = 5e-11
#: Extra nodes kept beyond each end of the distance range an ISO table must cover.
ISO_TABLE_MARGIN_NODES = 4
#: The most nodes of an ISO table's FFT or span (2²³: 128 MiB of complex FFT, 128 MiB of
#: nodes): our choice; a road beyond it is evaluated by its exact sum in Python.
ISO_TABLE_MAX_NODES = 1 << 23


def iso_fourth_derivative_bound(road: IsoRoad) -> float:
    """M4 = Σ A_i (2π n_i)⁴ (m / m⁴): a bound of |d⁴z/dx⁴| of the road's sum everywhere."""
    n = road.spatial_frequencies_cycles_per_m
    return float(np.sum(road.amplitudes_m * (2.0 * math.pi * n) ** 4))


def iso_table_error_bound(road: IsoRoad, spacing_m: float) -> tuple[float, float]:
    """Bounds of the ISO table's interpolation error at node spacing ``spacing_m`` (m).

    Returns
    -------
    tuple[float, float]
        (height bound in m, slope bound dz/dx in m/m): h⁴/384 · M4 and h³/24 · M4
        (module docstring). Multiply the second by the speed for ż_r (m/s). Rounding
        is not included.
    """
    m4 = iso_fourth_derivative_bound(road)
    return spacing_m**4 / 384.0 * m4, spacing_m**3 / 24.0 * m4


def iso_table_spacing_m(road: IsoRoad) -> float:
    """The largest node spacing (m) whose height bound is `ISO_TABLE_TOLERANCE_M`, at
    most `ISO_TABLE_MAX_SPACING_M` (the table uses the next finer grid of its FFT)."""
    m4 = iso_fourth_derivative_bound(road)
    return min(ISO_TABLE_MAX_SPACING_M, (384.0 * ISO_TABLE_TOLERANCE_M / m4) ** 0.25)


def _iso_coefficients(road: IsoRoad) -> tuple[np.ndarray, float, float]:
    """Complex amplitudes c_j = A_j e^{i φ_j}, the bin width Δn and the first frequency."""
    n = road.spatial_frequencies_cycles_per_m
    dn = (road.n_max_cycles_per_m - road.n_min_cycles_per_m) / road.n_components
    return road.amplitudes_m * np.exp(1j * road.phases_rad), dn, float(n[0])


def _smooth_size(n: int) -> int:
    """The smallest 2^a 3^b 5^c >= n (an FFT length numpy's pocketfft does fast)."""
    best = 1 << max(0, (n - 1).bit_length())
    p5 = 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            size = p35
            while size < n:
                size *= 2
            best = min(best, size)
            p35 *= 3
        p5 *= 5
    return best


def _iso_grid(road: IsoRoad) -> tuple[int, float]:
    """(M, P / M): the FFT size, the smallest 2^a 3^b 5^c at least the number of
    components and fine enough for `iso_table_spacing_m` (our choice of FFT lengths); and
    the node spacing (m)."""
    dn = (road.n_max_cycles_per_m - road.n_min_cycles_per_m) / road.n_components
    period_m = 1.0 / dn
    spacing = iso_table_spacing_m(road)
    size = _smooth_size(max(road.n_components, math.ceil(period_m / spacing)))
    while period_m / size > spacing:  # ceil's rounding
        size = _smooth_size(size + 1)
    return size, period_m / size


def iso_table(road: IsoRoad, x_min_m: float, x_max_m: float) -> tuple[int, float, np.ndarray]:
    """Heights and slopes of an ISO 8608 road on a uniform distance grid covering a range.

    With n_j = n_0 + j Δn, z(x) = Re[e^{i 2π n_0 x} S(x)], S(x) = Σ c_j e^{i 2π j Δn x}
    periodic in x with period P = 1/Δn, and z'(x) = Re[e^{i 2π n_0 x} T(x)] with
    T(x) = Σ i 2π n_j c_j e^{i 2π j Δn x}. On the grid x_m = m P / M (`_iso_grid`),
    S(x_m) = M ifft(c)_m and T(x_m) = M ifft(i 2π n_j c_j)_m exactly (to rounding), and
    z, dz/dx follow at every node m of the range (S, T taken at m mod M). A node's values
    depend on m only, not on the range asked for, so two tables of one road agree bit for
    bit where they overlap.

    Returns
    -------
    tuple[int, float, np.ndarray]
        (first, dx_m, nodes): the first node's index m (its distance is first · dx_m), the
        spacing (m) and an array (2, n) of heights z (m) and slopes dz/dx (m/m) at nodes
        first … first + n - 1.
    """
    c, _, n0 = _iso_coefficients(road)
    size, dx = _iso_grid(road)
    padded = np.zeros(size, dtype=complex)
    padded[: c.size] = c
    s = np.fft.ifft(padded) * size
    padded[: c.size] = 2j * math.pi * road.spatial_frequencies_cycles_per_m * c
    t = np.fft.ifft(padded) * size
    first = math.floor(x_min_m / dx) - ISO_TABLE_MARGIN_NODES
    last = math.ceil(x_max_m / dx) + ISO_TABLE_MARGIN_NODES
    m = np.arange(first, last + 1)
    # e^{i 2π n0 x} with the phase reduced exactly in cycles before the 2π.
    angle = 2.0 * math.pi * np.mod(n0 * dx * m.astype(float), 1.0)
    cos, sin = np.cos(angle), np.sin(angle)
    index = np.mod(m, size)
    s, t = s[index], t[index]
    nodes = np.empty((2, m.size))
    nodes[0] = cos * s.real - sin * s.imag
    nodes[1] = cos * t.real - sin * t.imag
    return first, dx, nodes
