"""Francis implicit double-shift QR sweeps on small SoA Hessenberg matrices, branch-free.

All unreduced diagonal blocks of one matrix are swept at once, each with its own shifts: the zero
subdiagonals split the matrix into independent blocks, and every static sweep position ``k`` reads
the masks ``z[k], z[k+1], z[k+2]`` (``z[k]``: ``h[k][k-1] == 0``) to know whether it starts a
block (start vector from the shift polynomial), chases a bulge, or does nothing (``tau = 0``).
A matrix is done when no block is larger than 2 x 2.

XLA on CPU does not fuse divisions and recomputes shared cheap values in every consumer, so the
code avoids divisions (one reciprocal per reflector) and pins the reflector of each position
(:func:`jifem.eig.hessenberg.pin`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jifem._typing import Array
from jifem.eig._soa import safe_div
from jifem.eig.hessenberg import pin

__all__ = ["negligible", "deflate", "shift_pair", "reflector", "sweep", "eig2", "extract"]

_abs = jnp.abs


def _not(b):
    return (not b) if isinstance(b, bool) else ~b


def _and(a, b):
    if isinstance(a, bool):
        return b if a else False
    if isinstance(b, bool):
        return a if b else False
    return a & b


def _or(a, b):
    if isinstance(a, bool):
        return True if a else b
    if isinstance(b, bool):
        return True if b else a
    return a | b


def negligible(sub, sup, d0, d1, m: int):
    """LAPACK xLAHQR deflation test (with the Ahues-Tisseur refinement), division-free.

    Args:
      sub: ``h[k][k-1]``; sup: ``h[k-1][k]``; d0: ``h[k-1][k-1]``; d1: ``h[k][k]``; arrays.
      m: matrix size (enters the underflow threshold).

    Returns:
      Bool array, true where ``h[k][k-1]`` may be set to zero.
    """
    dtype = sub.dtype
    ulp = jnp.finfo(dtype).eps
    smlnum = jnp.finfo(dtype).tiny * (m / ulp)
    asub, asup = _abs(sub), _abs(sup)
    tst = _abs(d0) + _abs(d1)
    ab = jnp.maximum(asub, asup)
    ba = jnp.minimum(asub, asup)
    dd = _abs(d0 - d1)
    aa = jnp.maximum(_abs(d1), dd)
    bb = jnp.minimum(_abs(d1), dd)
    s = aa + ab
    at = ba * ab <= jnp.maximum(smlnum * s, ulp * (bb * aa))
    return ((asub <= ulp * tst) & at) | (asub <= smlnum)


def deflate(h: list[list[Array | None]]) -> tuple[list[list[Array | None]], list]:
    """Set negligible subdiagonals to exactly zero.

    Returns:
      ``(h, z)``: the matrix and the masks ``z[0..m]`` (``z[k]`` true where ``h[k][k-1] == 0``;
      ``z[0]`` and ``z[m]`` are the Python constant ``True``).
    """
    m = len(h)
    h = [list(row) for row in h]
    z: list = [True]
    for k in range(1, m):
        small = negligible(h[k][k - 1], h[k - 1][k], h[k - 1][k - 1], h[k][k], m)
        small = small | (h[k][k - 1] == 0)
        h[k][k - 1] = jnp.where(small, 0, h[k][k - 1])
        z.append(small)
    z.append(True)
    return h, z


def shift_pair(h11, h12, h21, h22):
    """LAPACK xLAHQR shifts from a trailing 2 x 2 block, as ``(re, im)``: shifts ``re +- i im``.

    A complex pair is used as is; two real eigenvalues are replaced by the one closer to ``h22``
    taken twice. Unscaled (no overflow for the balanced, moderately sized entries used here).
    """
    p = (h11 - h22) * 0.5
    disc = p * p + h12 * h21  # eigenvalues (h11 + h22) / 2 +- sqrt(disc)
    tr = h22 + p
    rt = jnp.sqrt(_abs(disc))
    cplx = disc <= 0
    # real: the root closer to h22 is tr - sign(p) rt
    rr = tr - jnp.where(p >= 0, rt, -rt)
    re = jnp.where(cplx, tr, rr)
    im = jnp.where(cplx, rt, 0)
    return re, im


def reflector(x0, x1, x2):
    """Householder reflector for a 2- or 3-vector, one sqrt and one division.

    Returns ``(tau, v1, v2, tv1, tv2, beta)`` with ``P = I - tau v v^T``, ``v = (1, v1, v2)``,
    ``tv_i = tau v_i``, ``P x = (beta, 0, 0)``; ``tau = 0`` where ``(x1, x2) == 0``. ``x2`` may be
    ``None`` (a 2-vector).
    """
    xn2 = x1 * x1 if x2 is None else x1 * x1 + x2 * x2
    nz = xn2 > 0
    norm = jnp.sqrt(x0 * x0 + xn2)
    beta = jnp.where(x0 >= 0, -norm, norm)
    d = x0 - beta
    den = jnp.where(nz, beta * d, 1)
    q = 1 / den
    rb = d * q  # 1 / beta
    rd = beta * q  # 1 / (x0 - beta)
    tau = jnp.where(nz, 1 - x0 * rb, 0)
    tv1 = jnp.where(nz, -x1 * rb, 0)
    v1 = x1 * rd
    if x2 is None:
        return tau, v1, None, tv1, None, jnp.where(nz, beta, x0)
    tv2 = jnp.where(nz, -x2 * rb, 0)
    v2 = x2 * rd
    return tau, v1, v2, tv1, tv2, jnp.where(nz, beta, x0)


_pin = pin


def _pin_state(h, one):
    m = len(h)
    idx = [(i, j) for i in range(m) for j in range(m) if h[i][j] is not None]
    vals = pin(one, *(h[i][j] for i, j in idx))
    h = [[None] * m for _ in range(m)]
    for (i, j), v in zip(idx, vals):
        h[i][j] = v
    return h


def sweep(
    h: list[list[Array | None]],
    exceptional: Array | None = None,
    one: Array | None = None,
    pin_state: int = 2,
):
    """One Francis double-shift sweep on every unreduced block of size >= 3 of each matrix.

    Args:
      h: nested lists (m, m), upper Hessenberg (entries below the subdiagonal ``None``).
      exceptional: bool array of the batch shape; where true, use LAPACK's exceptional shifts.
      one: traced scalar 1.0; where given, each reflector is materialised once (see
        :func:`jifem.eig.hessenberg.pin`), which is faster on XLA:CPU.
      pin_state: with ``one``, also materialise the whole matrix every ``pin_state`` positions
        (0: never); cuts XLA's recomputation (the kernel uses m // 2 for m <= 8, see qr.iterate).

    Returns:
      ``(h, z)``: the swept Hessenberg matrix and the deflation masks found before the sweep.
    """
    m = len(h)
    h, z = deflate(h)
    # shifts of the block whose bottom row is b, for b = 1..m-1
    shifts: list = [None] * m
    for b in range(1, m):
        h11, h12, h21, h22 = h[b - 1][b - 1], h[b - 1][b], h[b][b - 1], h[b][b]
        if exceptional is not None:
            s = _abs(h21) + (_abs(h[b - 1][b - 2]) if b >= 2 else 0)
            e11 = 0.75 * s + h22
            h11 = jnp.where(exceptional, e11, h11)
            h12 = jnp.where(exceptional, -0.4375 * s, h12)
            h21 = jnp.where(exceptional, s, h21)
            h22 = jnp.where(exceptional, e11, h22)
        shifts[b] = shift_pair(h11, h12, h21, h22)
    # blk[t]: shifts of the block containing row t (those of its bottom row)
    blk: list = [None] * m
    blk[m - 1] = shifts[m - 1]
    for t in range(m - 2, 0, -1):
        blk[t] = tuple(jnp.where(z[t + 1], a, b) for a, b in zip(shifts[t], blk[t + 1]))
    blk[0] = blk[1]
    # start vectors (blocks are independent, so all are read before the chase)
    starts: list = [None] * (m - 1)
    for k in range(m - 1):
        re, im = blk[k]
        h00, h01, h10, h11 = h[k][k], h[k][k + 1], h[k + 1][k], h[k + 1][k + 1]
        d = h00 - re
        xs0 = h10 * h01 + d * d + im * im
        xs1 = h10 * (d + h11 - re)
        xs2 = h10 * h[k + 2][k + 1] if k + 2 < m else None
        starts[k] = (xs0, xs1, xs2)
    for k in range(m - 1):
        if pin_state and one is not None and k > 0 and k % pin_state == 0:
            h = _pin_state(h, one)
        top = z[k]
        active = _and(_not(z[k + 1]), _or(_not(z[k]), _not(z[k + 2])))
        has3 = k + 2 < m
        xs0, xs1, xs2 = starts[k]
        if k == 0:
            x0, x1, x2 = xs0, xs1, xs2
        else:
            x0 = jnp.where(top, xs0, h[k][k - 1])
            x1 = jnp.where(top, xs1, h[k + 1][k - 1])
            x2 = None
            if has3:
                b2 = h[k + 2][k - 1]
                x2 = xs2 if b2 is None else jnp.where(top, xs2, b2)
        tau, v1, v2, tv1, tv2, beta = reflector(x0, x1, x2)
        tau = jnp.where(active, tau, 0)
        tv1 = jnp.where(active, tv1, 0)
        if has3:
            tv2 = jnp.where(active, tv2, 0)
        if one is not None:
            if has3:
                tau, v1, v2, tv1, tv2, beta = _pin(one, tau, v1, v2, tv1, tv2, beta)
            else:
                tau, v1, tv1, beta = _pin(one, tau, v1, tv1, beta)
        rows = [k, k + 1] + ([k + 2] if has3 else [])
        vv = [None, v1, v2]
        tv = [tau, tv1, tv2]
        if k > 0:
            h[k][k - 1] = jnp.where(_and(active, _not(top)), beta, h[k][k - 1])
            for r in rows[1:]:
                h[r][k - 1] = None
        for j in range(k, m):  # P from the left on rows k..k+2
            col = [h[r][j] for r in rows]
            w = col[0] if col[0] is not None else 0
            for t in range(1, len(rows)):
                if col[t] is not None:
                    w = w + vv[t] * col[t]
            for t, r in enumerate(rows):
                h[r][j] = (-(tv[t] * w)) if col[t] is None else col[t] - tv[t] * w
        for r in range(min(k + 4, m)):  # P from the right on columns k..k+2
            row = [h[r][c] for c in rows]
            if all(e is None for e in row):
                continue
            w = row[0] if row[0] is not None else 0
            for t in range(1, len(rows)):
                if row[t] is not None:
                    w = w + row[t] * vv[t]
            for t, c in enumerate(rows):
                h[r][c] = (-(w * tv[t])) if row[t] is None else row[t] - w * tv[t]
    for i in range(m):  # the last bulge entries are zero up to rounding
        for j in range(0, i - 1):
            h[i][j] = None
    return h, z


def eig2(a, b, c, d):
    """Eigenvalues of [[a, b], [c, d]] as (re1, im1, re2, im2), in the stable form of xLANV2."""
    p = 0.5 * (a - d)
    bcmax = jnp.maximum(_abs(b), _abs(c))
    bcmis = jnp.minimum(_abs(b), _abs(c)) * jnp.sign(b) * jnp.sign(c)
    scale = jnp.maximum(_abs(p), bcmax)
    scale_ = jnp.where(scale > 0, scale, 1)
    zz = (p / scale_) * p + (bcmax / scale_) * bcmis
    sq = jnp.sqrt(scale_) * jnp.sqrt(_abs(zz))
    real = zz >= 0
    zr = p + jnp.where(p >= 0, sq, -sq)
    re1 = jnp.where(real, d + zr, d + p)
    re2 = jnp.where(real, d - safe_div(bcmax, zr) * bcmis, d + p)
    im = jnp.where(real, 0, sq)
    return re1, im, re2, -im


def extract(h: list[list[Array | None]]):
    """Eigenvalues of a deflated Hessenberg matrix and whether it is fully reduced.

    Returns:
      ``(re, im, done)``: lists of m arrays and a bool array; ``done`` is false where some block
      is larger than 2 x 2 (its diagonal is then returned in place of its eigenvalues).
    """
    m = len(h)
    h, z = deflate(h)
    done = True
    for k in range(1, m - 1):
        done = _and(done, _or(z[k], z[k + 1]))
    e2 = [eig2(h[k][k], h[k][k + 1], h[k + 1][k], h[k + 1][k + 1]) for k in range(m - 1)]
    re, im = [], []
    for k in range(m):
        r, i = h[k][k], jnp.zeros_like(h[k][k])
        if k + 1 < m:  # top of a 2 x 2 block
            t = _and(z[k], _and(_not(z[k + 1]), z[k + 2]))
            r, i = jnp.where(t, e2[k][0], r), jnp.where(t, e2[k][1], i)
        if k >= 1:  # bottom of a 2 x 2 block
            t = _and(z[k - 1], _and(_not(z[k]), z[k + 1]))
            r, i = jnp.where(t, e2[k - 1][2], r), jnp.where(t, e2[k - 1][3], i)
        re.append(r)
        im.append(i)
    return re, im, done
