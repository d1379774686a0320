"""Earth spherical-harmonic gravity: ICGEM reader and the perturbing acceleration.

The acceleration uses the V/W recursion of Cunningham (1970) in the form of
Montenbruck & Gill, *Satellite Orbits* (2000), sec. 3.2.4-3.2.5, eqs. (3.29)-(3.33),
with un-normalised coefficients obtained once from the fully normalised ones. For the
degrees this module accepts (<= 60) the un-normalised recursion stays far from
overflow and loses no significant accuracy in double precision; the shipped EGM96 file
stops at degree 20.

Only the **perturbing** part is returned: degrees 0 and 1 are excluded (the central term
is added by the dynamics with ``ForceModel.mu``; C10 = C11 = S11 = 0 in a geocentric
field). Positions and accelerations here are in the ITRF (Earth-fixed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "GfcFormatError",
    "GravityDegreeError",
    "GravityField",
    "SphericalHarmonicGravity",
    "egm96_path",
    "load_gfc",
]

MAX_SUPPORTED_DEGREE = 60  # un-normalised recursion limit accepted by this module


class GfcFormatError(ValueError):
    """An ICGEM .gfc file could not be read; ``value`` is the offending line or key."""

    def __init__(self, message: str, path: str, value: object) -> None:
        super().__init__(f"{path}: {message}: {value!r}")
        self.path = path
        self.value = value


class GravityDegreeError(ValueError):
    """A requested degree/order is not available; ``value`` is (degree, order)."""

    def __init__(self, message: str, value: tuple[int, int]) -> None:
        super().__init__(f"{message}: degree x order = {value[0]}x{value[1]}")
        self.value = value


@dataclass(frozen=True)
class GravityField:
    """A spherical-harmonic model, fully normalised (4 pi) coefficients.

    Attributes
    ----------
    gm : float
        Gravitational parameter of the model, m^3/s^2.
    radius : float
        Reference radius, m.
    c, s : ndarray, (max_degree + 1, max_degree + 1)
        Normalised C_nm, S_nm indexed ``[n, m]`` (zero above the diagonal).
    max_degree : int
        Degree the arrays hold.
    name, tide_system : str
        From the file header.

    """

    gm: float
    radius: float
    c: NDArray[np.float64]
    s: NDArray[np.float64]
    max_degree: int
    name: str = ""
    tide_system: str = ""


def egm96_path() -> Path:
    """Path of the shipped ``EGM96_deg20.gfc`` (package data of geosync_propagator)."""
    return Path(str(resources.files("geosync_propagator").joinpath("data/EGM96_deg20.gfc")))


def load_gfc(path: str | Path, max_degree: int | None = None) -> GravityField:
    """Read an ICGEM ``.gfc`` gravity field file.

    Parameters
    ----------
    path : str or Path
        File in the ICGEM format (header keys ``earth_gravity_constant``, ``radius``,
        ``max_degree``, optional ``norm``; data lines ``gfc L M C S [sigmas]``).
    max_degree : int, optional
        Keep degrees ``<= max_degree`` only (default: all in the file).

    Returns
    -------
    GravityField
        GM (m^3/s^2), radius (m) and normalised C, S arrays.

    """
    path = str(path)
    header: dict[str, str] = {}
    rows: list[tuple[int, int, float, float]] = []
    in_header = True
    with open(path, encoding="ascii", errors="replace") as handle:
        for line in handle:
            words = line.split()
            if not words:
                continue
            if in_header:
                if words[0] == "end_of_head":
                    in_header = False
                elif len(words) >= 2:
                    header.setdefault(words[0], words[1])
                continue
            if words[0] != "gfc":
                continue
            try:
                n, m = int(words[1]), int(words[2])
                c, s = (float(w.replace("D", "E").replace("d", "e")) for w in words[3:5])
            except (IndexError, ValueError) as err:
                raise GfcFormatError("bad data line", path, line.rstrip()) from err
            rows.append((n, m, c, s))
    if in_header:
        raise GfcFormatError("no end_of_head line", path, "end_of_head")
    try:
        gm = float(header["earth_gravity_constant"])
        radius = float(header["radius"])
        file_degree = int(header["max_degree"])
    except (KeyError, ValueError) as err:
        raise GfcFormatError("missing or bad header key", path, str(err)) from err
    norm = header.get("norm", "fully_normalized")
    if norm != "fully_normalized":
        raise GfcFormatError("only fully normalised coefficients are supported", path, norm)
    degree = file_degree if max_degree is None else int(max_degree)
    if not 0 <= degree <= file_degree:
        raise GravityDegreeError(f"{path} holds degree <= {file_degree}", (degree, degree))
    c = np.zeros((degree + 1, degree + 1))
    s = np.zeros((degree + 1, degree + 1))
    for n, m, cnm, snm in rows:
        if not 0 <= m <= n:
            raise GfcFormatError("order outside 0..degree", path, (n, m))
        if n <= degree:
            c[n, m], s[n, m] = cnm, snm
    return GravityField(
        gm, radius, c, s, degree, header.get("modelname", ""), header.get("tide_system", "")
    )


def _normalisation(n: int, m: int) -> float:
    """Factor N_nm with C_nm(unnormalised) = N_nm * C_nm(normalised), M&G eq. (3.14)."""
    delta = 1.0 if m == 0 else 2.0
    return math.sqrt(delta * (2 * n + 1) * math.factorial(n - m) / math.factorial(n + m))


class SphericalHarmonicGravity:
    """Perturbing gravity of a truncated field, degree ``2..degree``, order ``<= order``.

    Parameters
    ----------
    field : GravityField
        Normalised coefficients.
    degree, order : int
        Truncation N x M, ``0 <= order <= degree <= field.max_degree``. ``degree < 2``
        gives a zero perturbation.
    gm : float, optional
        Gravitational parameter scaling the harmonics, m^3/s^2 (default ``field.gm``;
        pass the propagation's ``mu`` to use one GM throughout).

    Notes
    -----
    The hot path is plain Python float arithmetic over precomputed coefficient and
    recursion tables with preallocated V/W rows (no NumPy allocation per call); for the
    4x4 case this is faster than any NumPy formulation of the same recursion.

    """

    def __init__(
        self, field: GravityField, degree: int, order: int | None = None, gm: float | None = None
    ) -> None:
        order = degree if order is None else order
        if not 0 <= order <= degree <= min(field.max_degree, MAX_SUPPORTED_DEGREE):
            raise GravityDegreeError(
                f"need 0 <= order <= degree <= {min(field.max_degree, MAX_SUPPORTED_DEGREE)}",
                (degree, order),
            )
        self.degree = degree
        self.order = order
        self.radius = field.radius
        self.gm = field.gm if gm is None else float(gm)
        nmax = degree + 1  # the acceleration needs V, W one degree higher
        mmax = min(order + 1, nmax)
        self._nmax, self._mmax = nmax, mmax
        self._v = [[0.0] * (mmax + 1) for _ in range(nmax + 1)]
        self._w = [[0.0] * (mmax + 1) for _ in range(nmax + 1)]
        # recursion tables (M&G eq. 3.30): for each m the list (n, (2n-1)/(n-m), (n+m-1)/(n-m))
        self._rec = [
            [(n, (2 * n - 1) / (n - m), (n + m - 1) / (n - m)) for n in range(m + 2, nmax + 1)]
            for m in range(mmax + 1)
        ]
        # terms (n+1, m, C, S, (n-m+2)(n-m+1), n-m+1) of M&G eq. (3.33), un-normalised
        self._terms = [
            (
                n + 1,
                m,
                float(field.c[n, m]) * _normalisation(n, m),
                float(field.s[n, m]) * _normalisation(n, m),
                float((n - m + 2) * (n - m + 1)),
                float(n - m + 1),
            )
            for n in range(2, degree + 1)
            for m in range(min(n, order) + 1)
        ]

        # The same recursion and terms as numpy tables for many points at once
        # (:meth:`acceleration_many`): per degree n the orders m with n >= m + 2 and their
        # (2n-1)/(n-m), (n+m-1)/(n-m); the terms as one matrix on the stacked V, W values.
        self.recursion_rows = [
            (n, np.array([a for m in range(mmax + 1) for nn, a, _ in self._rec[m] if nn == n]),
             np.array([b for m in range(mmax + 1) for nn, _, b in self._rec[m] if nn == n]))
            for n in range(2, nmax + 1)
        ]  # fmt: skip
        self.term_matrix = self._term_matrix()

    @property
    def table_shape(self) -> tuple[int, int]:
        """(degree + 2, order + 2) (capped at degree + 2): the V, W rows and columns."""
        return self._nmax + 1, self._mmax + 1

    def _term_matrix(self) -> NDArray[np.float64]:
        """(3, 2 * rows * cols) K with ``a / (gm / R^2) = K @ [V; W].reshape(-1, N)``.

        Eq. (3.33) as a linear map of the stacked V and W tables.
        """
        rows, cols = self.table_shape
        k = np.zeros((3, 2, rows, cols))
        v, w = 0, 1
        for n1, m, c, s, f, kz in self._terms:
            if m == 0:
                k[0, v, n1, 1] -= c
                k[1, w, n1, 1] -= c
            else:
                k[0, v, n1, m + 1] -= 0.5 * c
                k[0, w, n1, m + 1] -= 0.5 * s
                k[0, v, n1, m - 1] += 0.5 * f * c
                k[0, w, n1, m - 1] += 0.5 * f * s
                k[1, w, n1, m + 1] -= 0.5 * c
                k[1, v, n1, m + 1] += 0.5 * s
                k[1, w, n1, m - 1] -= 0.5 * f * c
                k[1, v, n1, m - 1] += 0.5 * f * s
            k[2, v, n1, m] -= kz * c
            k[2, w, n1, m] -= kz * s
        return k.reshape(3, -1)

    def recursion_many(self, r_itrf: NDArray[np.float64]) -> NDArray[np.float64]:
        """[V, W] (2, rows, cols, N) at ITRF points (N, 3), m: :meth:`_recursion` vectorised.

        The same operations on the same operands as the scalar recursion, each applied to
        all points (and, along a degree, to all orders) at once.
        """
        x, y, z = r_itrf[:, 0], r_itrf[:, 1], r_itrf[:, 2]
        radius = self.radius
        r2 = x * x + y * y + z * z
        rho = radius * radius / r2
        x0, y0, z0 = radius * x / r2, radius * y / r2, radius * z / r2
        rows, cols = self.table_shape
        vw = np.zeros((2, rows, cols, x.size))
        v, w = vw
        v[0, 0] = radius / np.sqrt(r2)
        for m in range(1, cols):
            k = 2 * m - 1
            vmm, wmm = v[m - 1, m - 1], w[m - 1, m - 1]
            v[m, m], w[m, m] = k * (x0 * vmm - y0 * wmm), k * (x0 * wmm + y0 * vmm)
        for m in range(min(cols, rows - 1)):
            vw[:, m + 1, m] = ((2 * m + 1) * z0) * vw[:, m, m]
        for n, a, b in self.recursion_rows:
            k = a.size
            vw[:, n, :k] = (a[:, None] * z0) * vw[:, n - 1, :k] - (b[:, None] * rho) * vw[
                :, n - 2, :k]  # fmt: skip
        return vw

    def acceleration_many(self, r_itrf: ArrayLike) -> NDArray[np.float64]:
        """Perturbing acceleration (N, 3), m/s^2 ITRF, at ITRF points (N, 3), m.

        :meth:`acceleration_xyz` for all points at once: the same recursion
        (:meth:`recursion_many`), the term sum of eq. (3.33) as one product with
        ``term_matrix`` (``einsum``, no threaded BLAS for these small products), which
        sums the terms in another order: within ``2 * rows * cols`` units of round-off of
        the sum of the terms' magnitudes (Higham 2002, eq. 3.5).
        """
        r = np.asarray(r_itrf, dtype=np.float64)
        if r.ndim != 2 or r.shape[1] != 3:
            raise ValueError(f"r_itrf must have shape (N, 3), got {r.shape}")
        if not self._terms:
            return np.zeros_like(r)
        vw = self.recursion_many(r).reshape(-1, r.shape[0])
        scale = self.gm / (self.radius * self.radius)
        return np.einsum("in,ji->nj", vw, self.term_matrix) * scale

    def _recursion(self, x: float, y: float, z: float, nmax: int, mmax: int) -> None:
        """Fill V_nm, W_nm (n <= nmax, m <= mmax) at ITRF point (x, y, z), m."""
        v, w, radius = self._v, self._w, self.radius
        r2 = x * x + y * y + z * z
        rho = radius * radius / r2
        x0, y0, z0 = radius * x / r2, radius * y / r2, radius * z / r2
        vmm, wmm = radius / math.sqrt(r2), 0.0
        for m in range(mmax + 1):
            if m > 0:
                k = 2 * m - 1
                vmm, wmm = k * (x0 * vmm - y0 * wmm), k * (x0 * wmm + y0 * vmm)
            v[m][m], w[m][m] = vmm, wmm
            if m + 1 <= nmax:
                k = 2 * m + 1
                v1, w1 = k * z0 * vmm, k * z0 * wmm
                v[m + 1][m], w[m + 1][m] = v1, w1
                v2, w2 = vmm, wmm
                for n, a, b in self._rec[m]:
                    if n > nmax:
                        break
                    v1, v2 = a * z0 * v1 - b * rho * v2, v1
                    w1, w2 = a * z0 * w1 - b * rho * w2, w1
                    v[n][m], w[n][m] = v1, w1

    def acceleration_xyz(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        """Perturbing acceleration (m/s^2, ITRF) at ITRF position (x, y, z) in m."""
        if not self._terms:
            return 0.0, 0.0, 0.0
        self._recursion(x, y, z, self._nmax, self._mmax)
        v, w = self._v, self._w
        ax = ay = az = 0.0
        for n1, m, c, s, f, k in self._terms:
            vn, wn = v[n1], w[n1]
            if m == 0:
                ax -= c * vn[1]
                ay -= c * wn[1]
            else:
                vp, wp, vm, wm = vn[m + 1], wn[m + 1], vn[m - 1], wn[m - 1]
                ax += 0.5 * ((-c * vp - s * wp) + f * (c * vm + s * wm))
                ay += 0.5 * ((-c * wp + s * vp) + f * (-c * wm + s * vm))
            az += k * (-c * vn[m] - s * wn[m])
        scale = self.gm / (self.radius * self.radius)
        return ax * scale, ay * scale, az * scale

    def acceleration(self, r_itrf: ArrayLike) -> NDArray[np.float64]:
        """Perturbing acceleration (3,), m/s^2 in ITRF, at ITRF position ``r_itrf`` (m)."""
        x, y, z = (float(c) for c in np.asarray(r_itrf, dtype=np.float64))
        return np.array(self.acceleration_xyz(x, y, z))

    def potential(self, r_itrf: ArrayLike) -> float:
        """Perturbing potential U - GM/r (m^2/s^2, positive convention) at ``r_itrf`` (m).

        ``acceleration`` is the gradient of this function (M&G eq. 3.27-3.28).
        """
        x, y, z = (float(c) for c in np.asarray(r_itrf, dtype=np.float64))
        self._recursion(x, y, z, self.degree, min(self.order, self.degree))
        total = 0.0
        for n1, m, c, s, _, _ in self._terms:
            total += c * self._v[n1 - 1][m] + s * self._w[n1 - 1][m]
        return self.gm / self.radius * total
