"""The noise density of ``w`` (SPEC §1, §9): ``uniform`` on D or ``truncated-normal``.

SPEC §1 only needs the support D of the density (the qualitative step never looks at the
density itself); the quantitative second step (SPEC §9, paper §4.5) needs the masses
``P(w_d ∈ [l, h])`` of intervals, one dimension at a time (the components are independent).

* ``uniform`` — the density ``1/λ(D)`` on D (the default);
* ``truncated-normal`` — per dimension ``N(0, σ_d²)`` conditioned on ``[d_lo, d_hi]``.

Both are log-concave, so the mass of a window of fixed width as a function of its position is
unimodal (Prékopa): SPEC §9's "minimum at an endpoint, maximum at the clamped mode" rests on
that. Every mass is returned as a rigorous enclosure ``[lo, hi]``: each float operation is
correctly rounded (error ≤ ½ ulp) and then moved one ulp outward; ``erfc`` (libm, not correctly
rounded) is widened by a relative :data:`ERFC_PAD` (2⁻⁴⁰ — thousands of ulps, far beyond any
libm's error) plus :data:`TINY` for underflow.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

from ..errors import InternalError, SpecError
from .interval import fraction_bounds

DENSITIES = ("uniform", "truncated-normal")
ERFC_PAD = 2.0 ** -40
TINY = 1e-300
_SQRT2 = (math.nextafter(math.sqrt(2.0), -math.inf), math.nextafter(math.sqrt(2.0), math.inf))
_erfc = np.frompyfunc(math.erfc, 1, 1)


def _down(x):
    return np.nextafter(x, -np.inf)


def _up(x):
    return np.nextafter(x, np.inf)


@dataclass(frozen=True)
class NoiseModel:
    """The density of ``w`` on the box D (SPEC §9): ``density`` in :data:`DENSITIES`, ``sigma``
    one σ per dimension for ``truncated-normal`` (``None`` for ``uniform``)."""

    density: str
    box: tuple[tuple[Fraction, ...], tuple[Fraction, ...]]
    sigma: tuple[Fraction, ...] | None = None

    @property
    def dim(self) -> int:
        return len(self.box[0])

    def describe(self) -> dict[str, Any]:
        """The density as JSON (``summary.json``, ``probability.npz``'s meta)."""
        return {"density": self.density,
                "sigma": None if self.sigma is None else [float(s) for s in self.sigma],
                "box": [[str(v) for v in self.box[0]], [str(v) for v in self.box[1]]]}

    # -- the bounds of D, per dimension, as float enclosures -------------------------------
    def _d(self, d: int) -> tuple[tuple[float, float], tuple[float, float]]:
        return fraction_bounds(self.box[0][d]), fraction_bounds(self.box[1][d])

    def _sig(self, d: int) -> tuple[float, float]:
        """An enclosure of σ_d·√2."""
        if self.sigma is None:
            raise InternalError("a uniform density has no σ")
        s_lo, s_hi = fraction_bounds(self.sigma[d])
        return float(_down(s_lo * _SQRT2[0])), float(_up(s_hi * _SQRT2[1]))

    def _q(self, d: int, x, upper: bool):
        """An upper (or lower) bound of ``Q(x) = P(N(0, σ_d²) ≥ x) = ½ erfc(x / (σ_d √2))`` for
        ``x ≥ 0`` (arrays)."""
        s_lo, s_hi = self._sig(d)
        x = np.asarray(x, dtype=float)
        t = _down(x / s_hi) if upper else _up(x / s_lo)      # Q is decreasing in t
        t = np.maximum(t, 0.0)
        e = np.asarray(_erfc(t), dtype=float) * 0.5          # halving is exact (no underflow here)
        if upper:
            return np.minimum(0.5, _up(e * (1 + ERFC_PAD)) + TINY)
        return np.maximum(0.0, _down(e * (1 - ERFC_PAD)))

    def _normal_mass(self, d: int, l, h, upper: bool):
        """A bound of the untruncated normal mass of ``[l, h]`` (``l < h``), through upper tails
        of non-negative arguments only (no cancellation near 1)."""
        l, h = np.broadcast_arrays(np.asarray(l, float), np.asarray(h, float))
        out = np.zeros(l.shape)
        a = l >= 0                 # [l, h] right of the mean: Q(l) − Q(h)
        b = ~a & (h <= 0)          # left of it: Q(−h) − Q(−l)
        c = ~a & ~b                # around it: 1 − Q(−l) − Q(h)
        plus, minus = upper, not upper    # a term added is bounded the way of the result
        if a.any():
            out[a] = self._q(d, l[a], plus) - self._q(d, h[a], minus)
        if b.any():
            out[b] = self._q(d, -h[b], plus) - self._q(d, -l[b], minus)
        if c.any():
            out[c] = (1.0 - self._q(d, -l[c], minus)) - self._q(d, h[c], minus)
            # two roundings
            out[c] = _up(_up(out[c])) if upper else _down(_down(out[c]))
        out[a | b] = _up(out[a | b]) if upper else _down(out[a | b])
        return out

    def mass(self, d: int, l_in, h_in, l_out, h_out) -> tuple[np.ndarray, np.ndarray]:
        """Bounds ``[lo, hi]`` of ``P(w_d ∈ [l, h])`` for every window with ``[l_in, h_in] ⊆
        [l, h] ⊆ [l_out, h_out]`` (arrays that broadcast): ``lo`` the mass of the inner window
        rounded down, ``hi`` that of the outer one rounded up (mass grows with the window)."""
        (dl_lo, dl_hi), (dh_lo, dh_hi) = self._d(d)
        li = np.maximum(np.asarray(l_in, float), dl_hi)     # inner window ∩ inner D
        hi_ = np.minimum(np.asarray(h_in, float), dh_lo)
        lo_w = np.maximum(np.asarray(l_out, float), dl_lo)  # outer window ∩ outer D
        ho_w = np.minimum(np.asarray(h_out, float), dh_hi)
        inner = hi_ > li
        outer = ho_w > lo_w
        if self.density == "uniform":
            w_lo = _down(hi_ - li)
            w_hi = _up(ho_w - lo_w)
            z_lo, z_hi = _down(dh_lo - dl_hi), _up(dh_hi - dl_lo)   # λ(D), enclosed
            lo = _down(w_lo / z_hi)
            hi = _up(w_hi / z_lo)
        else:
            z_lo = float(self._normal_mass(d, dl_hi, dh_lo, upper=False))
            z_hi = float(self._normal_mass(d, dl_lo, dh_hi, upper=True))
            safe_i = np.where(inner, li, 0.0), np.where(inner, hi_, 1.0)
            safe_o = np.where(outer, lo_w, 0.0), np.where(outer, ho_w, 1.0)
            lo = _down(self._normal_mass(d, *safe_i, upper=False) / z_hi)
            hi = _up(self._normal_mass(d, *safe_o, upper=True) / max(z_lo, TINY))
        lo = np.where(inner, np.clip(lo, 0.0, 1.0), 0.0)
        hi = np.where(outer, np.clip(hi, 0.0, 1.0), 0.0)
        return lo, hi

    def best_window(self, d: int, width: tuple[float, float]) -> tuple[float, float, float]:
        """For windows of width L ∈ ``width`` (an enclosure): an enclosure ``[s_lo, s_hi]`` of a
        lower end ``s*`` at which ``P(w_d ∈ [s, s + L])`` is largest, and an upper bound of that
        largest mass. ``s* = clip(−L/2, min(d_lo, d_hi − L), max(d_lo, d_hi − L))``: a window
        inside D centred on the mode 0 as far as D allows (or covering D when L ≥ λ(D));
        for either density (both are symmetric about 0 before truncation)."""
        (dl_lo, dl_hi), (dh_lo, dh_hi) = self._d(d)
        L_lo, L_hi = width
        x_lo, x_hi = -L_hi / 2, -L_lo / 2
        a_lo, a_hi = float(_down(dh_lo - L_hi)), float(_up(dh_hi - L_lo))
        m1_lo, m1_hi = min(dl_lo, a_lo), min(dl_hi, a_hi)
        m2_lo, m2_hi = max(dl_lo, a_lo), max(dl_hi, a_hi)
        s_lo = min(max(x_lo, m1_lo), m2_lo)
        s_hi = min(max(x_hi, m1_hi), m2_hi)
        top = float(self.mass(d, 0.0, 0.0, s_lo, float(_up(s_hi + L_hi)))[1])
        return s_lo, s_hi, top

    # -- sampling (closed-loop simulation) -------------------------------------------------
    def sample(self, rng: np.random.Generator, size: int) -> np.ndarray:
        """``size`` draws of w, ``(size, n)``, from the declared density on D."""
        lo = np.array([float(v) for v in self.box[0]])
        hi = np.array([float(v) for v in self.box[1]])
        if self.density == "uniform":
            return rng.uniform(lo, hi, size=(size, self.dim))
        out = np.empty((size, self.dim))
        for d in range(self.dim):
            sig = float(self.sigma[d]) if self.sigma is not None else 1.0
            mode = min(max(0.0, lo[d]), hi[d])
            # rejection from a normal proposal if it lands in D often, else from a uniform one
            z = 0.5 * (math.erfc(-hi[d] / (sig * math.sqrt(2))) - math.erfc(-lo[d] / (sig * math.sqrt(2))))
            todo = np.arange(size)
            while len(todo):
                if z >= 0.25:
                    w = rng.normal(0.0, sig, size=len(todo))
                    ok = (w >= lo[d]) & (w <= hi[d])
                else:
                    w = rng.uniform(lo[d], hi[d], size=len(todo))
                    ok = rng.random(len(todo)) < np.exp((mode ** 2 - w ** 2) / (2 * sig ** 2))
                out[todo[ok], d] = w[ok]
                todo = todo[~ok]
        return out


def make_noise(box, density: Any = "uniform", sigma: Any = None,
               convert=lambda v, field: Fraction(v)) -> NoiseModel:
    """Validate the density fields of ``[noise]`` (SPEC §9) for the box D; ``convert(value,
    field)`` turns one σ into a rational (the spec's exact-decimal reading)."""
    n = len(box[0])
    if not isinstance(density, str) or density not in DENSITIES:
        raise SpecError("noise.density", f"unknown density {density!r}",
                        'use "uniform" (the default) or "truncated-normal"')
    if density == "uniform":
        if sigma is not None:
            raise SpecError("noise.sigma", "a uniform density has no σ",
                            'drop sigma, or set density = "truncated-normal"')
        return NoiseModel("uniform", box, None)
    if sigma is None:
        raise SpecError("noise.sigma", "missing for the truncated-normal density",
                        f"give one standard deviation per dimension, e.g. sigma = {[0.01] * n}")
    if isinstance(sigma, np.ndarray):
        sigma = sigma.tolist()
    if isinstance(sigma, (int, float, str, Fraction)) and not isinstance(sigma, bool):
        sigma = [sigma] * n
    if not isinstance(sigma, (list, tuple)) or len(sigma) != n:
        raise SpecError("noise.sigma", f"expected {n} standard deviations, got {sigma!r}",
                        "give one σ per state dimension (or one number for all)")
    sig = []
    for d, s in enumerate(sigma):
        if isinstance(s, bool):
            raise SpecError(f"noise.sigma[{d}]", f"{s!r} is not a number", "give a positive σ")
        q = convert(s, f"noise.sigma[{d}]")
        if q <= 0:
            raise SpecError(f"noise.sigma[{d}]", f"σ = {float(q)} is not positive",
                            "give a positive standard deviation")
        sig.append(q)
    return NoiseModel("truncated-normal", box, tuple(sig))


def uniform(box) -> NoiseModel:
    """The default: the uniform density on D."""
    return NoiseModel("uniform", box, None)
