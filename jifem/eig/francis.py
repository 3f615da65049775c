"""Francis implicit double-shift QR sweeps on small SoA Hessenberg matrices, branch-free.

All unreduced diagonal blocks of one matrix are swept at once, each with its own shifts: the zero
subdiagonals split the matrix into independent blocks, and every static sweep position ``k`` reads
the masks ``z[k], z[k+1], z[k+2]`` (``z[k]``: ``h[k][k-1] == 0``) to know whether it starts a
block (start vector from the shift polynomial), chases a bulge, or does nothing (``tau = 0``).
A matrix is done when no block is larger than 2 x 2.
"""

from __future__ import annotations

import jax.numpy as jnp

from jifem._typing import Array
from jifem.eig._soa import safe_div
from jifem.eig.hessenberg import householder


def _abs(x):
    return jnp.abs(x)


def deflate(h: list[list[Array | None]]) -> tuple[list[list[Array | None]], list]:
    """Set negligible subdiagonals to exactly zero (LAPACK xLAHQR test, Ahues-Tisseur refinement).

    Returns:
      ``(h, z)``: the matrix and the masks ``z[0..m]`` (``z[k]`` true where ``h[k][k-1] == 0``;
      ``z[0]`` and ``z[m]`` are the Python constant ``True``).
    """
    m = len(h)
    dtype = h[0][0].dtype
    ulp = jnp.finfo(dtype).eps
    safmin = jnp.finfo(dtype).tiny
    smlnum = safmin * (m / ulp)
    h = [list(row) for row in h]
    z: list = [True]
    for k in range(1, m):
        sub = _abs(h[k][k - 1])
        tst = _abs(h[k - 1][k - 1]) + _abs(h[k][k])
        ab = jnp.maximum(sub, _abs(h[k - 1][k]))
        ba = jnp.minimum(sub, _abs(h[k - 1][k]))
        aa = jnp.maximum(_abs(h[k][k]), _abs(h[k - 1][k - 1] - h[k][k]))
        bb = jnp.minimum(_abs(h[k][k]), _abs(h[k - 1][k - 1] - h[k][k]))
        s = aa + ab
        s = jnp.where(s > 0, s, 1)
        small = (sub <= ulp * tst) & (ba * (ab / s) <= jnp.maximum(smlnum, ulp * (bb * (aa / s))))
        small = small | (sub <= smlnum)
        h[k][k - 1] = jnp.where(small, 0, h[k][k - 1])
        z.append(h[k][k - 1] == 0)
    z.append(True)
    return h, z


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


def shift_pair(h11, h12, h21, h22):
    """LAPACK xLAHQR shifts from a trailing 2 x 2 block: (rt1r, rt1i, rt2r, rt2i).

    A complex pair is used as is; two real eigenvalues are replaced by the one closer to ``h22``
    taken twice.
    """
    s = _abs(h11) + _abs(h12) + _abs(h21) + _abs(h22)
    s = jnp.where(s > 0, s, 1)
    h11, h12, h21, h22 = h11 / s, h12 / s, h21 / s, h22 / s
    tr = (h11 + h22) / 2
    det = (h11 - tr) * (h22 - tr) - h12 * h21
    rtdisc = jnp.sqrt(_abs(det))
    cplx = det >= 0
    r1 = tr + rtdisc
    r2 = tr - rtdisc
    rr = jnp.where(_abs(r1 - h22) <= _abs(r2 - h22), r1, r2)
    re = jnp.where(cplx, tr, rr) * s
    im = jnp.where(cplx, rtdisc, 0) * s
    return re, im, re, -im


def sweep(h: list[list[Array | None]], exceptional: Array | None = None):
    """One Francis double-shift sweep on every unreduced block of size >= 3 of each matrix.

    Args:
      h: nested lists (m, m), upper Hessenberg (entries below the subdiagonal ``None``).
      exceptional: bool array of the batch shape; where true, use LAPACK's exceptional shifts.

    Returns:
      ``(h, z)``: the swept Hessenberg matrix and the deflation masks found before the sweep.
    """
    m = len(h)
    h, z = deflate(h)
    # shifts of the block whose bottom row is b, for b = 1..m-1; propagated up to block tops
    shifts: list = [None] * m
    for b in range(1, m):
        h11, h12, h21, h22 = h[b - 1][b - 1], h[b - 1][b], h[b][b - 1], h[b][b]
        if exceptional is not None:
            s = _abs(h[b][b - 1]) + (_abs(h[b - 1][b - 2]) if b >= 2 else 0)
            e11 = 0.75 * s + h22
            h11 = jnp.where(exceptional, e11, h11)
            h12 = jnp.where(exceptional, -0.4375 * s, h12)
            h21 = jnp.where(exceptional, s, h21)
            h22 = jnp.where(exceptional, e11, h22)
        shifts[b] = shift_pair(h11, h12, h21, h22)
    blk = [None] * m  # blk[t]: shifts of the block containing row t (its bottom's)
    blk[m - 1] = shifts[m - 1]
    for t in range(m - 2, 0, -1):
        blk[t] = tuple(jnp.where(z[t + 1], a, b) for a, b in zip(shifts[t], blk[t + 1]))
    blk[0] = blk[1]
    for k in range(m - 1):
        top = z[k]
        active = _and(_not(z[k + 1]), _or(_not(z[k]), _not(z[k + 2])))
        x3_exists = k + 2 < m
        # start vector at a block top
        rt1r, rt1i, rt2r, rt2i = blk[k]
        h00, h01, h10, h11 = h[k][k], h[k][k + 1], h[k + 1][k], h[k + 1][k + 1]
        s = _abs(h00 - rt2r) + _abs(rt2i) + _abs(h10)
        s = jnp.where(s > 0, s, 1)
        h21s = h10 / s
        xs0 = h21s * h01 + (h00 - rt1r) * ((h00 - rt2r) / s) - rt1i * (rt2i / s)
        xs1 = h21s * (h00 + h11 - rt1r - rt2r)
        xs2 = h21s * h[k + 2][k + 1] if x3_exists else None
        if k == 0:
            x0, x1, x2 = xs0, xs1, xs2
        else:
            x0 = jnp.where(top, xs0, h[k][k - 1])
            x1 = jnp.where(top, xs1, h[k + 1][k - 1])
            if x3_exists:
                b2 = h[k + 2][k - 1]
                x2 = xs2 if b2 is None else jnp.where(top, xs2, b2)
            else:
                x2 = None
        xs = [x1] + ([x2] if x3_exists else [])
        tau, v, beta = householder(x0, xs)
        if not isinstance(active, bool):
            tau = jnp.where(active, tau, 0)
        elif not active:
            continue
        rows = [k, k + 1] + ([k + 2] if x3_exists else [])
        vv = [None] + v
        if k > 0:
            h[k][k - 1] = jnp.where(_and(active, _not(top)), beta, h[k][k - 1])
            for r in rows[1:]:
                h[r][k - 1] = None
        tv = [tau] + [tau * vi for vi in v]
        for j in range(k, m):
            col = [h[r][j] for r in rows]
            w = col[0] if col[0] is not None else 0
            for t in range(1, len(rows)):
                if col[t] is not None:
                    w = w + vv[t] * col[t]
            for t, r in enumerate(rows):
                h[r][j] = (-(tv[t] * w)) if col[t] is None else col[t] - tv[t] * w
        for r in range(min(k + 4, m)):
            row = [h[r][c] for c in rows]
            if all(e is None for e in row):
                continue
            w = row[0] if row[0] is not None else 0
            for t in range(1, len(rows)):
                if row[t] is not None:
                    w = w + row[t] * vv[t]
            for t, c in enumerate(rows):
                h[r][c] = (-(w * tv[t])) if row[t] is None else row[t] - w * tv[t]
    # drop the last bulge entries (zero up to rounding)
    for i in range(m):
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
