"""Compiled (numba) inner loops of the remesher's passes, and the decimation of dense scans
(`decimate`: shortest-edge collapses, one at a time, from a sorted queue and a heap). Private:
used by facegeo.mesh.preprocess and facegeo.mesh.topology; each remesher kernel does what the
numpy code it replaced did, loop by loop."""

from __future__ import annotations

import numba as nb
import numpy as np

from facegeo.core.jit import wait_for_compile

_jit = nb.njit(cache=True, nogil=True)

# a warm-up compiling these kernels (facegeo.workflow.jobs.warm_kernels): load them from its cache
wait_for_compile(__file__)


# Copies written as loops (of the first rows of `dst`): numba compiles an array-to-slice
# assignment (``a[:n] = b``) with an error path that formats both shapes as strings, about
# 15 s of compile time per array rank.
@_jit
def _copy1(dst, src):
    for i in range(src.shape[0]):
        dst[i] = src[i]


@_jit
def _copy2(dst, src):
    for i in range(src.shape[0]):
        for j in range(src.shape[1]):
            dst[i, j] = src[i, j]


@_jit
def _before(a, b):
    """``a`` sorts strictly before ``b`` as in numpy (NaN last)."""
    return a < b or (b != b and a == a)


# numba's own ``np.argsort`` compiles its generic merge and quick sorts for every key type,
# about 12 s of a fresh clone's compile; this bottom-up merge sort is a fraction of that
@_jit
def stable_argsort(keys):
    """(n,) int64: ``np.argsort(keys, kind="stable")`` (equal keys keep their order)."""
    n = keys.shape[0]
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        order[i] = i
    tmp = np.empty(n, dtype=np.int64)
    width = 1
    while width < n:
        for lo in range(0, n, 2 * width):
            mid = min(lo + width, n)
            hi = min(lo + 2 * width, n)
            i, j, k = lo, mid, lo
            while i < mid and j < hi:
                if _before(keys[order[j]], keys[order[i]]):
                    tmp[k] = order[j]
                    j += 1
                else:
                    tmp[k] = order[i]
                    i += 1
                k += 1
            while i < mid:
                tmp[k] = order[i]
                i += 1
                k += 1
            while j < hi:
                tmp[k] = order[j]
                j += 1
                k += 1
        order, tmp = tmp, order
        width *= 2
    return order


@_jit
def csr_adjacency(E, n):
    """Symmetric adjacency of unique sorted edges `E` (e, 2), ``E[:, 0] < E[:, 1]``:
    (indptr (n + 1,), indices) with each row sorted ascending."""
    deg = np.zeros(n, dtype=np.int64)
    for i in range(E.shape[0]):
        deg[E[i, 0]] += 1
        deg[E[i, 1]] += 1
    indptr = np.zeros(n + 1, dtype=np.int64)
    for v in range(n):
        indptr[v + 1] = indptr[v] + deg[v]
    fill = indptr[:-1].copy()
    indices = np.empty(indptr[n], dtype=np.int64)
    # edges sorted by (lo, hi): row r receives its smaller neighbours (edges (u, r), in
    # increasing u) before its larger ones (edges (r, v), in increasing v)
    for i in range(E.shape[0]):
        u, v = E[i, 0], E[i, 1]
        indices[fill[u]] = v
        fill[u] += 1
        indices[fill[v]] = u
        fill[v] += 1
    return indptr, indices


@_jit
def scatter_min(out, idx, val):
    """``np.minimum.at(out, idx, val)`` in place."""
    for i in range(idx.shape[0]):
        j = idx[i]
        if val[i] < out[j]:
            out[j] = val[i]


@_jit
def row_min(indptr, indices, values):
    """``min(values[v], min over the neighbours u of v of values[u])`` for every v."""
    n = indptr.shape[0] - 1
    out = values.copy()
    for v in range(n):
        for k in range(indptr[v], indptr[v + 1]):
            x = values[indices[k]]
            if x < out[v]:
                out[v] = x
    return out


@_jit
def has_edge(indptr, indices, a, b):
    """(k,) bool: is ``(a[i], b[i])`` an edge (binary search in sorted CSR rows)."""
    out = np.zeros(a.shape[0], dtype=np.bool_)
    for i in range(a.shape[0]):
        lo, hi = indptr[a[i]], indptr[a[i] + 1]
        x = b[i]
        while lo < hi:
            mid = (lo + hi) // 2
            if indices[mid] < x:
                lo = mid + 1
            else:
                hi = mid
        out[i] = lo < indptr[a[i] + 1] and indices[lo] == x
    return out


@_jit
def common_neighbours(indptr, indices, a, b):
    """(k,) int64: number of common neighbours of ``a[i]`` and ``b[i]`` (sorted rows)."""
    out = np.zeros(a.shape[0], dtype=np.int64)
    for i in range(a.shape[0]):
        p, pe = indptr[a[i]], indptr[a[i] + 1]
        q, qe = indptr[b[i]], indptr[b[i] + 1]
        c = 0
        while p < pe and q < qe:
            x, y = indices[p], indices[q]
            if x == y:
                c += 1
                p += 1
                q += 1
            elif x < y:
                p += 1
            else:
                q += 1
        out[i] = c
    return out


@_jit
def no_long_edges(indptr, indices, V, ends, target, max_len):
    """(k,) bool: every neighbour of ``ends[i]`` lies within `max_len` of ``target[i]``."""
    out = np.ones(ends.shape[0], dtype=np.bool_)
    for i in range(ends.shape[0]):
        e = ends[i]
        for k in range(indptr[e], indptr[e + 1]):
            u = indices[k]
            dx = target[i, 0] - V[u, 0]
            dy = target[i, 1] - V[u, 1]
            dz = target[i, 2] - V[u, 2]
            if np.sqrt(dx * dx + dy * dy + dz * dz) > max_len:
                out[i] = False
                break
    return out


@_jit
def vertex_triangles(F, n):
    """CSR incidence vertex -> triangles (indptr (n + 1,), triangles in increasing order)."""
    indptr = np.zeros(n + 1, dtype=np.int64)
    for t in range(F.shape[0]):
        for k in range(3):
            indptr[F[t, k] + 1] += 1
    for v in range(n):
        indptr[v + 1] += indptr[v]
    fill = indptr[:-1].copy()
    tri = np.empty(3 * F.shape[0], dtype=np.int64)
    for t in range(F.shape[0]):
        for k in range(3):
            v = F[t, k]
            tri[fill[v]] = t
            fill[v] += 1
    return indptr, tri


@_jit
def collapse_keeps_normals(V, F, indptr, vt, a, b, ends, target, cos_min):
    """(k,) bool: moving ``ends[i]`` to ``target[i]`` turns no triangle round it (other than
    the ones on edge ``(a[i], b[i])``, which vanish) by more than ``arccos(cos_min)``, nor
    makes one degenerate."""
    out = np.ones(a.shape[0], dtype=np.bool_)
    P = np.empty((3, 3))
    for i in range(a.shape[0]):
        e = ends[i]
        for k in range(indptr[e], indptr[e + 1]):
            t = vt[k]
            both = 0
            for j in range(3):
                if F[t, j] == a[i] or F[t, j] == b[i]:
                    both += 1
            if both == 2:
                continue
            for j in range(3):
                for c in range(3):
                    P[j, c] = V[F[t, j], c]
            ux, uy, uz = P[1, 0] - P[0, 0], P[1, 1] - P[0, 1], P[1, 2] - P[0, 2]
            wx, wy, wz = P[2, 0] - P[0, 0], P[2, 1] - P[0, 1], P[2, 2] - P[0, 2]
            ox, oy, oz = uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx
            for j in range(3):
                if F[t, j] == e:
                    for c in range(3):
                        P[j, c] = target[i, c]
            ux, uy, uz = P[1, 0] - P[0, 0], P[1, 1] - P[0, 1], P[1, 2] - P[0, 2]
            wx, wy, wz = P[2, 0] - P[0, 0], P[2, 1] - P[0, 1], P[2, 2] - P[0, 2]
            nx, ny, nz = uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx
            dot = ox * nx + oy * ny + oz * nz
            nn = np.sqrt(ox * ox + oy * oy + oz * oz) * np.sqrt(nx * nx + ny * ny + nz * nz)
            if nn <= 0 or dot < cos_min * nn:
                out[i] = False
                break
    return out


@_jit
def edge_half_edges(he2e, n_edges):
    """First and second half-edge (in increasing index) of every edge, (e,) each, -1 if none."""
    first = np.full(n_edges, -1, dtype=np.int64)
    second = np.full(n_edges, -1, dtype=np.int64)
    for h in range(he2e.shape[0]):
        e = he2e[h]
        if first[e] < 0:
            first[e] = h
        elif second[e] < 0:
            second[e] = h
    return first, second


@_jit
def _cross(p, q, r):
    ux, uy, uz = q[0] - p[0], q[1] - p[1], q[2] - p[2]
    wx, wy, wz = r[0] - p[0], r[1] - p[1], r[2] - p[2]
    return uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx


@_jit
def _agree(x0, x1, x2, y0, y1, y2, cos_min):
    nn = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2) * np.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    return nn > 0 and x0 * y0 + x1 * y1 + x2 * y2 >= cos_min * nn


@_jit
def flip_candidates(V, F, h1, h2, val, tgt, indptr, indices, cos_min):
    """For interior edges with half-edges ``h1``/``h2`` (``a -> b`` in triangle ``t1``,
    ``b -> a`` in ``t2``; ``c``, ``d`` the opposite corners): the quad (a, b, c, d), the
    valence gain of flipping to ``(c, d)``, and whether the flip is allowed (gain > 0, both
    ends keep valence > 3, ``c != d``, ``(c, d)`` not already an edge, and the new triangles
    ``(a, d, c)``, ``(d, b, c)`` agree with each other and with the old pair's normal within
    ``arccos(cos_min)``)."""
    k = h1.shape[0]
    a = np.empty(k, dtype=np.int64)
    b = np.empty(k, dtype=np.int64)
    c = np.empty(k, dtype=np.int64)
    d = np.empty(k, dtype=np.int64)
    gain = np.empty(k, dtype=np.int64)
    ok = np.zeros(k, dtype=np.bool_)
    for i in range(k):
        t1, k1 = h1[i] // 3, h1[i] % 3
        t2, k2 = h2[i] // 3, h2[i] % 3
        ai, bi, ci = F[t1, k1], F[t1, (k1 + 1) % 3], F[t1, (k1 + 2) % 3]
        di = F[t2, (k2 + 2) % 3]
        a[i], b[i], c[i], d[i] = ai, bi, ci, di
        before = (abs(val[ai] - tgt[ai]) + abs(val[bi] - tgt[bi]) + abs(val[ci] - tgt[ci])
                  + abs(val[di] - tgt[di]))
        after = (abs(val[ai] - 1 - tgt[ai]) + abs(val[bi] - 1 - tgt[bi])
                 + abs(val[ci] + 1 - tgt[ci]) + abs(val[di] + 1 - tgt[di]))
        g = before - after
        gain[i] = g
        if not (g > 0 and val[ai] > 3 and val[bi] > 3 and ci != di):
            continue
        # (c, d) already an edge?
        lo, hi = indptr[ci], indptr[ci + 1]
        end = hi
        while lo < hi:
            mid = (lo + hi) // 2
            if indices[mid] < di:
                lo = mid + 1
            else:
                hi = mid
        if lo < end and indices[lo] == di:
            continue
        n1 = _cross(V[ai], V[di], V[ci])
        n2 = _cross(V[di], V[bi], V[ci])
        o1 = _cross(V[F[t1, 0]], V[F[t1, 1]], V[F[t1, 2]])
        o2 = _cross(V[F[t2, 0]], V[F[t2, 1]], V[F[t2, 2]])
        s0, s1, s2 = o1[0] + o2[0], o1[1] + o2[1], o1[2] + o2[2]
        ok[i] = (_agree(n1[0], n1[1], n1[2], n2[0], n2[1], n2[2], cos_min)
                 and _agree(n1[0], n1[1], n1[2], s0, s1, s2, cos_min)
                 and _agree(n2[0], n2[1], n2[2], s0, s1, s2, cos_min))
    return a, b, c, d, gain, ok


@_jit
def _counting_order(key, items, n):
    """`items` stably sorted by ``key[items]`` (keys in [0, n))."""
    start = np.zeros(n + 1, dtype=np.int64)
    for i in range(items.shape[0]):
        start[key[items[i]] + 1] += 1
    for v in range(n):
        start[v + 1] += start[v]
    out = np.empty(items.shape[0], dtype=np.int64)
    for i in range(items.shape[0]):
        k = key[items[i]]
        out[start[k]] = items[i]
        start[k] += 1
    return out


@_jit
def edge_table(F, n):
    """``np.unique`` of the undirected half-edge keys of `F` (m, 3) in O(m): unique edges
    (e, 2) sorted by (lo, hi), the edge of every half-edge ``3 t + k`` and the triangles on
    each edge."""
    m = F.shape[0]
    H = 3 * m
    lo = np.empty(H, dtype=np.int64)
    hi = np.empty(H, dtype=np.int64)
    for t in range(m):
        for k in range(3):
            u, v = F[t, k], F[t, (k + 1) % 3]
            h = 3 * t + k
            if u < v:
                lo[h], hi[h] = u, v
            else:
                lo[h], hi[h] = v, u
    # two stable counting sorts (by hi, then by lo): order sorts the half-edges by (lo, hi)
    by_hi = _counting_order(hi, np.arange(H), n)
    order = _counting_order(lo, by_hi, n)
    he2e = np.empty(H, dtype=np.int64)
    E = np.empty((H, 2), dtype=np.int64)
    count = np.zeros(H, dtype=np.int64)
    e = -1
    for i in range(H):
        h = order[i]
        if e < 0 or lo[h] != E[e, 0] or hi[h] != E[e, 1]:
            e += 1
            E[e, 0], E[e, 1] = lo[h], hi[h]
        he2e[h] = e
        count[e] += 1
    return E[:e + 1].copy(), he2e, count[:e + 1].copy()


@_jit
def split_designated(te, L, allowed):
    """For every triangle (edges `te` (m, 3)), the position (0-2) of its longest allowed edge
    (by length, then edge index; the first position when none is allowed), as
    ``np.argmax`` of the rank that sorts allowed edges by (length, index), -1 for the rest."""
    m = te.shape[0]
    k = np.zeros(m, dtype=np.int64)
    for t in range(m):
        best = 0
        for j in range(1, 3):
            x, y = te[t, j], te[t, best]
            if not allowed[x]:
                continue
            if not allowed[y] or L[x] > L[y] or (L[x] == L[y] and x > y):
                best = j
        k[t] = best
    return k


@_jit
def _key_greater(lo, hi, x, y):
    """Is edge of half-edge `x` after the edge of `y` in (lo, hi) order (the edge-index
    order of `edge_table`)?"""
    return lo[x] > lo[y] or (lo[x] == lo[y] and hi[x] > hi[y])


@_jit
def split_rounds(V, F, twin, flags, use_flags, max_len, max_rounds):
    """Rounds of longest-edge bisection, as ``preprocess._split_pass`` repeated until no
    edge splits (at most `max_rounds`), with the twin half-edges updated in place of a new
    edge table every round.

    Parameters: `V` (n, 3), `F` (m, 3) int64 (every edge on at most two triangles,
    consistently oriented), `twin` (3m,) the opposite half-edge of ``3 t + k`` or -1 on the
    boundary, `flags` (n,) bool (only edges with a flagged end split when `use_flags`).
    Returns V, F, twin, flags and the number of splits. Same vertices and triangles, in the
    same order, as the round-by-round numpy code: an edge splits when it is longer than
    `max_len` and the longest (by length, then (lo, hi)) edge of every triangle on it; new
    vertices are numbered in (lo, hi) order of their edges; the kept triangles come first,
    then the halves ``(a, m, c)`` and then ``(m, b, c)`` of the split ones, in order.
    """
    total = 0
    for _ in range(max_rounds):
        m = F.shape[0]
        n = V.shape[0]
        H = 3 * m
        lo = np.empty(H, dtype=np.int64)
        hi = np.empty(H, dtype=np.int64)
        L = np.empty(H)
        allowed = np.empty(H, dtype=np.bool_)
        for h in range(H):
            t, k = h // 3, h % 3
            u, v = F[t, k], F[t, (k + 1) % 3]
            if u > v:
                u, v = v, u
            lo[h], hi[h] = u, v
            dx = V[u, 0] - V[v, 0]
            dy = V[u, 1] - V[v, 1]
            dz = V[u, 2] - V[v, 2]
            L[h] = np.sqrt(dx * dx + dy * dy + dz * dz)
            allowed[h] = (not use_flags) or flags[u] or flags[v]
        kk = np.zeros(m, dtype=np.int64)
        for t in range(m):
            best = 0
            for j in range(1, 3):
                x, y = 3 * t + j, 3 * t + best
                if not allowed[x]:
                    continue
                if (not allowed[y] or L[x] > L[y]
                        or (L[x] == L[y] and _key_greater(lo, hi, x, y))):
                    best = j
            kk[t] = best
        # selected edges, by their first half-edge (the smaller of the pair)
        cand = np.empty(m, dtype=np.int64)
        nsel = 0
        for t in range(m):
            h = 3 * t + kk[t]
            g = twin[h]
            if g >= 0 and g < h:
                continue
            if not (allowed[h] and L[h] > max_len):
                continue
            if g >= 0 and kk[g // 3] != g % 3:
                continue
            cand[nsel] = h
            nsel += 1
        if nsel == 0:
            break
        cand = cand[:nsel]
        keys = np.empty(nsel, dtype=np.int64)
        for i in range(nsel):
            keys[i] = lo[cand[i]] * n + hi[cand[i]]
        order = stable_argsort(keys)  # keys unique: the order of any sort
        mid = np.full(m, -1, dtype=np.int64)      # new vertex on the split edge of t
        Vn = np.empty((n + nsel, 3))
        _copy2(Vn, V)
        fn = np.empty(n + nsel, dtype=np.bool_)
        _copy1(fn, flags)
        for r in range(nsel):
            h = cand[order[r]]
            u, v = lo[h], hi[h]
            for c in range(3):
                Vn[n + r, c] = 0.5 * (V[u, c] + V[v, c])
            fn[n + r] = flags[u] or flags[v]
            mid[h // 3] = n + r
            g = twin[h]
            if g >= 0:
                mid[g // 3] = n + r
        # new triangle numbering: kept ones first, then the (a, m, c) halves, then (m, b, c)
        pos = np.empty(m, dtype=np.int64)
        kept = 0
        for t in range(m):
            if mid[t] < 0:
                pos[t] = kept
                kept += 1
        ns = m - kept
        r = 0
        for t in range(m):
            if mid[t] >= 0:
                pos[t] = kept + r
                r += 1
        mn = kept + 2 * ns
        Fn = np.empty((mn, 3), dtype=np.int64)
        tw = np.empty(3 * mn, dtype=np.int64)
        for t in range(m):
            if mid[t] < 0:
                for k in range(3):
                    Fn[pos[t], k] = F[t, k]
        for t in range(m):
            if mid[t] >= 0:
                k0 = kk[t]
                a, b, c = F[t, k0], F[t, (k0 + 1) % 3], F[t, (k0 + 2) % 3]
                A, B = pos[t], pos[t] + ns
                Fn[A, 0], Fn[A, 1], Fn[A, 2] = a, mid[t], c
                Fn[B, 0], Fn[B, 1], Fn[B, 2] = mid[t], b, c
        # new half-edge of an old one that is not on a split edge
        newh = np.empty(H, dtype=np.int64)
        for t in range(m):
            if mid[t] < 0:
                for k in range(3):
                    newh[3 * t + k] = 3 * pos[t] + k
            else:
                k0 = kk[t]
                newh[3 * t + k0] = -1
                newh[3 * t + (k0 + 1) % 3] = 3 * (pos[t] + ns) + 1   # b -> c
                newh[3 * t + (k0 + 2) % 3] = 3 * pos[t] + 2          # c -> a
        for t in range(m):
            if mid[t] < 0:
                for k in range(3):
                    g = twin[3 * t + k]
                    tw[3 * pos[t] + k] = newh[g] if g >= 0 else -1
            else:
                k0 = kk[t]
                A, B = pos[t], pos[t] + ns
                g = twin[3 * t + k0]
                if g >= 0:
                    t2 = g // 3
                    tw[3 * A] = 3 * (pos[t2] + ns)     # a -> m  against  m -> a
                    tw[3 * B] = 3 * pos[t2]            # m -> b  against  b -> m
                else:
                    tw[3 * A] = -1
                    tw[3 * B] = -1
                tw[3 * A + 1] = 3 * B + 2
                tw[3 * B + 2] = 3 * A + 1
                g = twin[3 * t + (k0 + 2) % 3]
                tw[3 * A + 2] = newh[g] if g >= 0 else -1
                g = twin[3 * t + (k0 + 1) % 3]
                tw[3 * B + 1] = newh[g] if g >= 0 else -1
        V, F, twin, flags = Vn, Fn, tw, fn
        total += nsel
    return V, F, twin, flags, total


@_jit
def collapse_pass(V, F, E, count, min_len, max_len, cos_min):
    """One pass of ``preprocess._collapse_pass`` after its edge table (`E`, `count` of
    `edge_table`): collapse an independent set of edges shorter than `min_len` (link
    condition, no new edge longer than `max_len`, boundary kept on the boundary, no triangle
    normal turning past ``arccos(cos_min)``). Returns the compacted V, F and the number of
    collapses (V, F unchanged when none)."""
    n = V.shape[0]
    ne = E.shape[0]
    L = np.empty(ne)
    for e in range(ne):
        u, v = E[e, 0], E[e, 1]
        dx = V[u, 0] - V[v, 0]
        dy = V[u, 1] - V[v, 1]
        dz = V[u, 2] - V[v, 2]
        L[e] = np.sqrt(dx * dx + dy * dy + dz * dz)
    bvert = np.zeros(n, dtype=np.bool_)
    for e in range(ne):
        if count[e] == 1:
            bvert[E[e, 0]] = True
            bvert[E[e, 1]] = True
    nc = 0
    for e in range(ne):
        if L[e] < min_len and count[e] <= 2:
            nc += 1
    if nc == 0:
        return V, F, 0
    indptr, indices = csr_adjacency(E, n)
    cand = np.empty(nc, dtype=np.int64)
    ca = np.empty(nc, dtype=np.int64)
    cb = np.empty(nc, dtype=np.int64)
    tg = np.empty((nc, 3))
    k = 0
    for e in range(ne):
        if not (L[e] < min_len and count[e] <= 2):
            continue
        a, b = E[e, 0], E[e, 1]
        isb = count[e] == 1
        ba, bb = bvert[a], bvert[b]
        if ba and bb and not isb:
            continue
        for c in range(3):
            if ba and not bb:
                tg[k, c] = V[a, c]
            elif bb and not ba:
                tg[k, c] = V[b, c]
            else:
                tg[k, c] = 0.5 * (V[a, c] + V[b, c])
        cand[k], ca[k], cb[k] = e, a, b
        k += 1
    cand, ca, cb, tg = cand[:k], ca[:k], cb[:k], tg[:k]
    isb = np.empty(k, dtype=np.bool_)
    for i in range(k):
        isb[i] = count[cand[i]] == 1
    common = common_neighbours(indptr, indices, ca, cb)
    ok = no_long_edges(indptr, indices, V, ca, tg, max_len) & no_long_edges(
        indptr, indices, V, cb, tg, max_len)
    for i in range(k):
        ok[i] = ok[i] and common[i] == (1 if isb[i] else 2)
    keep = np.flatnonzero(ok)
    if keep.shape[0] == 0:
        return V, F, 0
    cand, ca, cb, tg = cand[keep], ca[keep], cb[keep], tg[keep]
    k = cand.shape[0]
    # independent set: closed one-rings of selected edges are disjoint; priority by
    # (length, edge index)
    Lc = np.empty(k)
    for i in range(k):
        Lc[i] = L[cand[i]]
    order = stable_argsort(Lc)
    p = np.empty(k, dtype=np.int64)
    for r in range(k):
        p[order[r]] = r
    prio = np.full(n, np.iinfo(np.int64).max, dtype=np.int64)
    scatter_min(prio, ca, p)
    scatter_min(prio, cb, p)
    m2 = row_min(indptr, indices, prio)
    sel = np.empty(k, dtype=np.bool_)
    for i in range(k):
        sel[i] = p[i] == m2[ca[i]] and p[i] == m2[cb[i]]
    idx = np.flatnonzero(sel)
    ca, cb, tg = ca[idx], cb[idx], tg[idx]
    vptr, vt = vertex_triangles(F, n)
    ok = collapse_keeps_normals(V, F, vptr, vt, ca, cb, ca, tg, cos_min) & \
        collapse_keeps_normals(V, F, vptr, vt, ca, cb, cb, tg, cos_min)
    idx = np.flatnonzero(ok)
    if idx.shape[0] == 0:
        return V, F, 0
    Vn = V.copy()
    remap = np.arange(n)
    for i in idx:
        for c in range(3):
            Vn[ca[i], c] = tg[i, c]
        remap[cb[i]] = ca[i]
    m = F.shape[0]
    used = np.zeros(n, dtype=np.bool_)
    tk = np.zeros(m, dtype=np.bool_)
    nt = 0
    for t in range(m):
        x, y, z = remap[F[t, 0]], remap[F[t, 1]], remap[F[t, 2]]
        if x != y and y != z and z != x:
            tk[t] = True
            nt += 1
            used[x] = True
            used[y] = True
            used[z] = True
    new = np.empty(n, dtype=np.int64)
    nv = 0
    for v in range(n):
        new[v] = nv
        if used[v]:
            nv += 1
    Vo = np.empty((nv, 3))
    for v in range(n):
        if used[v]:
            for c in range(3):
                Vo[new[v], c] = Vn[v, c]
    Fo = np.empty((nt, 3), dtype=np.int64)
    j = 0
    for t in range(m):
        if tk[t]:
            for c in range(3):
                Fo[j, c] = new[remap[F[t, c]]]
            j += 1
    return Vo, Fo, idx.shape[0]


@_jit
def flip_pass(V, F, E, he2e, count, cos_min):
    """One pass of ``preprocess._flip_pass`` after its edge table (`E`, `he2e`, `count` of
    `edge_table`): flip an independent set of interior edges (`flip_candidates`; priority
    by gain, then edge order; the four vertices of selected quads disjoint). Returns the new
    triangles and the number of flips (`F` itself when none)."""
    n = V.shape[0]
    ne = E.shape[0]
    bvert = np.zeros(n, dtype=np.bool_)
    val = np.zeros(n, dtype=np.int64)
    ni = 0
    for e in range(ne):
        val[E[e, 0]] += 1
        val[E[e, 1]] += 1
        if count[e] == 1:
            bvert[E[e, 0]] = True
            bvert[E[e, 1]] = True
        elif count[e] == 2:
            ni += 1
    if ni == 0:
        return F, 0
    tgt = np.empty(n, dtype=np.int64)
    for v in range(n):
        tgt[v] = 4 if bvert[v] else 6
    first, second = edge_half_edges(he2e, ne)
    h1 = np.empty(ni, dtype=np.int64)
    h2 = np.empty(ni, dtype=np.int64)
    j = 0
    for e in range(ne):
        if count[e] == 2:
            h1[j], h2[j] = first[e], second[e]
            j += 1
    indptr, indices = csr_adjacency(E, n)
    a, b, c, d, gain, ok = flip_candidates(V, F, h1, h2, val, tgt, indptr, indices, cos_min)
    idx = np.flatnonzero(ok)
    k = idx.shape[0]
    if k == 0:
        return F, 0
    # priority: gain descending, ties by candidate order (stable sort of -gain)
    neg = np.empty(k, dtype=np.int64)
    for i in range(k):
        neg[i] = -gain[idx[i]]
    order = stable_argsort(neg)
    prio_e = np.empty(k, dtype=np.int64)
    for r in range(k):
        prio_e[order[r]] = r
    prio = np.full(n, np.iinfo(np.int64).max, dtype=np.int64)
    for i in range(k):
        q = idx[i]
        for v in (a[q], b[q], c[q], d[q]):
            if prio_e[i] < prio[v]:
                prio[v] = prio_e[i]
    Fn = F.copy()
    nf = 0
    for i in range(k):
        q = idx[i]
        p = prio_e[i]
        if prio[a[q]] == p and prio[b[q]] == p and prio[c[q]] == p and prio[d[q]] == p:
            t1, t2 = h1[q] // 3, h2[q] // 3
            Fn[t1, 0], Fn[t1, 1], Fn[t1, 2] = a[q], d[q], c[q]
            Fn[t2, 0], Fn[t2, 1], Fn[t2, 2] = d[q], b[q], c[q]
            nf += 1
    return Fn, nf


# --------------------------------------------------------------------------- decimation
# A binary min-heap of candidate collapses: ``heap[i]`` holds an entry id and ``hkey[i]`` its
# key, side by side so that a sift reads the heap's own arrays; entry `x` is the edge
# ``(ea[x], eb[x])`` (ea < eb), its length when pushed and the versions of both ends then.
# Order: (length, ea, eb), so that the pops, and the decimated mesh, do not depend on the
# order of the pushes among equal lengths.


@_jit
def _entry_less(kx, ky, ea, eb, x, y):
    return kx < ky or (kx == ky and (ea[x] < ea[y] or (ea[x] == ea[y] and eb[x] < eb[y])))


@_jit
def _heap_push(heap, hkey, size, ea, eb, x, k):
    """Push entry `x` with key `k` (the arrays have room); returns the new size."""
    i = size
    while i > 0:
        p = (i - 1) >> 1
        if not _entry_less(k, hkey[p], ea, eb, x, heap[p]):
            break
        heap[i] = heap[p]
        hkey[i] = hkey[p]
        i = p
    heap[i] = x
    hkey[i] = k
    return size + 1


@_jit
def _heap_pop(heap, hkey, size, ea, eb):
    """Remove the smallest entry; returns it and the new size."""
    top = heap[0]
    size -= 1
    x = heap[size]
    k = hkey[size]
    i = 0
    while True:
        c = 2 * i + 1
        if c >= size:
            break
        if c + 1 < size and _entry_less(hkey[c + 1], hkey[c], ea, eb, heap[c + 1], heap[c]):
            c += 1
        if not _entry_less(hkey[c], k, ea, eb, heap[c], x):
            break
        heap[i] = heap[c]
        hkey[i] = hkey[c]
        i = c
    heap[i] = x
    hkey[i] = k
    return top, size


@_jit
def _grow1(x, size):
    y = np.empty(size, dtype=x.dtype)
    _copy1(y, x)
    return y


@_jit
def _prune(v, head, nxt, alive_t):
    """Unlink the corners of dead triangles from the corner list of vertex `v`."""
    prev = -1
    c = head[v]
    while c >= 0:
        nc = nxt[c]
        if not alive_t[c // 3]:
            if prev < 0:
                head[v] = nc
            else:
                nxt[prev] = nc
        else:
            prev = c
        c = nc


@_jit
def _dist(V, u, P):
    dx = V[u, 0] - P[0]
    dy = V[u, 1] - P[1]
    dz = V[u, 2] - P[2]
    return np.sqrt(dx * dx + dy * dy + dz * dz)


@_jit
def _collapse_allowed(V, F, head, nxt, mark, stamp, a, b, P, max_len, cos_min):
    """Whether edge (a, b) may collapse to the point `P` (3,): the link condition (the ends
    have exactly the common neighbours of an edge: the opposite corners of its one or two
    triangles), no neighbour farther than `max_len` from `P`, and no other triangle round
    `a` or `b` turning its normal by more than ``arccos(cos_min)`` or becoming degenerate.
    The corner lists of `a` and `b` hold live triangles only (`_prune`). Uses ``mark``
    (n,) with the value `stamp` (and ``stamp + 1``) as a work array."""
    # triangles on the edge, and the neighbours of a
    on_edge = 0
    c = head[a]
    while c >= 0:
        t = c // 3
        has_b = False
        for j in range(3):
            u = F[t, j]
            if u == b:
                has_b = True
            elif u != a:
                mark[u] = stamp
        if has_b:
            on_edge += 1
        c = nxt[c]
    if on_edge == 0 or on_edge > 2:
        return False
    # common neighbours (each counted once: mark moves to stamp + 1)
    common = 0
    c = head[b]
    while c >= 0:
        t = c // 3
        for j in range(3):
            u = F[t, j]
            if u != a and u != b and mark[u] == stamp:
                mark[u] = stamp + 1
                common += 1
        c = nxt[c]
    if common != on_edge:
        return False
    for end in (a, b):
        c = head[end]
        while c >= 0:
            t = c // 3
            both = 0
            for j in range(3):
                u = F[t, j]
                if u == a or u == b:
                    both += 1
                elif _dist(V, u, P) > max_len:
                    return False
            if both == 1:
                p0, p1, p2 = F[t, 0], F[t, 1], F[t, 2]
                o = _cross(V[p0], V[p1], V[p2])
                q0 = P if p0 == end else V[p0]
                q1 = P if p1 == end else V[p1]
                q2 = P if p2 == end else V[p2]
                nn = _cross(q0, q1, q2)
                if not _agree(o[0], o[1], o[2], nn[0], nn[1], nn[2], cos_min):
                    return False
            c = nxt[c]
    return True


@_jit
def _boundary_neighbour(v, partner, F, head, nxt):
    """The other end of a boundary edge at boundary vertex `v` than `partner`: a neighbour
    in exactly one triangle of `v` (the corner list of `v` holds live triangles only); -1
    when there is none."""
    c = head[v]
    while c >= 0:
        t = c // 3
        for j in range(3):
            x = F[t, j]
            if x == v or x == partner:
                continue
            k = 0
            d = head[v]
            while d >= 0:
                s = d // 3
                if F[s, 0] == x or F[s, 1] == x or F[s, 2] == x:
                    k += 1
                d = nxt[d]
            if k == 1:
                return x
        c = nxt[c]
    return -1


@_jit
def _segment_distance(V, p, a, b):
    """Distance from vertex `p` to the segment between vertices `a` and `b`, mm."""
    ux, uy, uz = V[b, 0] - V[a, 0], V[b, 1] - V[a, 1], V[b, 2] - V[a, 2]
    wx, wy, wz = V[p, 0] - V[a, 0], V[p, 1] - V[a, 1], V[p, 2] - V[a, 2]
    uu = ux * ux + uy * uy + uz * uz
    s = 0.0 if uu <= 0 else min(1.0, max(0.0, (ux * wx + uy * wy + uz * wz) / uu))
    dx, dy, dz = wx - s * ux, wy - s * uy, wz - s * uz
    return np.sqrt(dx * dx + dy * dy + dz * dz)


@_jit
def decimate(V, F, E, boundary, locked, min_len, max_len, cos_min):
    """Collapse edges shorter than `min_len`, shortest first, one at a time (a heap of
    candidates; each collapse updates the corner lists of its two vertices and pushes the
    edges of the merged vertex again).

    An edge collapses when neither end is `locked` (non-manifold vertices), it is not an
    interior edge between two `boundary` vertices, and `_collapse_allowed` holds; a boundary
    end stays put (the edge collapses onto it), else the ends meet at the midpoint. Of a
    boundary edge, the end nearer the segment from the other end to its next boundary
    neighbour goes: boundary vertices are input boundary vertices, unmoved. A refused edge is
    dropped until an end moves again. So holes are neither opened nor closed (a three-edge loop fails the link
    condition) and the mesh stays edge-manifold.

    Parameters: `V` (n, 3) float64 mm, `F` (m, 3) int64 (every edge on at most two
    triangles), `E` (e, 2) its edges (`edge_table`), `boundary`, `locked` (n,) bool. Returns the compacted V, F (vertices and
    triangles that remain keep their order) and the number of collapses.
    """
    n = V.shape[0]
    m = F.shape[0]
    V = V.copy()
    F = F.copy()
    bnd = boundary.copy()
    alive_t = np.ones(m, dtype=np.bool_)
    alive_v = np.ones(n, dtype=np.bool_)
    ver = np.zeros(n, dtype=np.int64)
    mark = np.zeros(n, dtype=np.int64)
    stamp = 1
    # corner lists: head[v] -> corner 3 t + k -> nxt[...] ... -1
    head = np.full(n, -1, dtype=np.int64)
    nxt = np.full(3 * m, -1, dtype=np.int64)
    for c in range(3 * m - 1, -1, -1):
        v = F[c // 3, c % 3]
        nxt[c] = head[v]
        head[v] = c
    # the short edges of the input (not on a locked vertex)
    ne = E.shape[0]
    L = np.empty(ne)
    short = 0
    for e in range(ne):
        L[e] = _dist(V, E[e, 0], V[E[e, 1]])
        if L[e] < min_len and not (locked[E[e, 0]] or locked[E[e, 1]]):
            short += 1
    cand = np.empty(short, dtype=np.int64)
    short = 0
    for e in range(ne):
        if L[e] < min_len and not (locked[E[e, 0]] or locked[E[e, 1]]):
            cand[short] = e
            short += 1
    Ls = np.empty(short)
    for i in range(short):
        Ls[i] = L[cand[i]]
    order = stable_argsort(Ls)   # stable: ties stay in (lo, hi) order
    # the short edges of the input, in (length, lo, hi) order, are read from a sorted queue
    # (`front` its next entry), the edges pushed again after a collapse from a heap: the next
    # candidate is the smaller of the two heads
    cap = short + 16
    hkey = np.empty(cap)
    ea = np.empty(cap, dtype=np.int64)
    eb = np.empty(cap, dtype=np.int64)
    eva = np.zeros(cap, dtype=np.int64)
    evb = np.zeros(cap, dtype=np.int64)
    heap = np.empty(cap, dtype=np.int64)
    qkey = np.empty(short)
    for r in range(short):
        e = cand[order[r]]
        qkey[r], ea[r], eb[r] = L[e], E[e, 0], E[e, 1]
    front = 0
    size = 0
    n_entries = short
    P = np.empty(3)
    collapses = 0
    while front < short or size > 0:
        if size > 0 and (front == short or _entry_less(hkey[0], qkey[front], ea, eb,
                                                       heap[0], front)):
            x, size = _heap_pop(heap, hkey, size, ea, eb)
        else:
            x = front
            front += 1
        a, b = ea[x], eb[x]
        if not (alive_v[a] and alive_v[b]) or eva[x] != ver[a] or evb[x] != ver[b]:
            continue
        isb_a, isb_b = bnd[a], bnd[b]
        _prune(a, head, nxt, alive_t)
        _prune(b, head, nxt, alive_t)
        # boundary edge: exactly one triangle on it (counted in _collapse_allowed); find it
        on_edge = 0
        c = head[a]
        while c >= 0:
            t = c // 3
            if F[t, 0] == b or F[t, 1] == b or F[t, 2] == b:
                on_edge += 1
            c = nxt[c]
        if isb_a and isb_b and on_edge != 1:
            continue
        keep, gone = a, b
        if isb_a and isb_b:
            # a boundary edge: the end whose removal moves the boundary less goes (onto the
            # other), so boundary vertices stay input boundary vertices, corners kept
            xa = _boundary_neighbour(a, b, F, head, nxt)
            xb = _boundary_neighbour(b, a, F, head, nxt)
            if xa < 0 or xb < 0:
                continue
            if _segment_distance(V, a, b, xa) < _segment_distance(V, b, a, xb):
                keep, gone = b, a
        elif isb_b:
            keep, gone = b, a
        if isb_a or isb_b:
            for j in range(3):
                P[j] = V[keep, j]
        else:
            for j in range(3):
                P[j] = 0.5 * (V[a, j] + V[b, j])
        ok = _collapse_allowed(V, F, head, nxt, mark, stamp, a, b, P, max_len, cos_min)
        stamp += 2
        if not ok:
            continue
        # collapse `gone` into `keep`
        for j in range(3):
            V[keep, j] = P[j]
        c = head[gone]
        tail = -1
        while c >= 0:
            t = c // 3
            if F[t, 0] == keep or F[t, 1] == keep or F[t, 2] == keep:
                alive_t[t] = False
            else:
                F[t, c % 3] = keep
            tail = c
            c = nxt[c]
        if tail >= 0:
            nxt[tail] = head[keep]
            head[keep] = head[gone]
        head[gone] = -1
        alive_v[gone] = False
        bnd[keep] = isb_a or isb_b
        ver[keep] += 1
        collapses += 1
        _prune(keep, head, nxt, alive_t)
        # the edges of the merged vertex, again (each once: mark the neighbours)
        c = head[keep]
        while c >= 0:
            t = c // 3
            for j in range(3):
                u = F[t, j]
                if u == keep or mark[u] == stamp or locked[u]:
                    continue
                mark[u] = stamp
                d = _dist(V, u, V[keep])
                if d < min_len:
                    if n_entries == cap:
                        cap *= 2
                        hkey = _grow1(hkey, cap)
                        ea = _grow1(ea, cap)
                        eb = _grow1(eb, cap)
                        eva = _grow1(eva, cap)
                        evb = _grow1(evb, cap)
                        heap = _grow1(heap, cap)
                    lo, hi = (u, keep) if u < keep else (keep, u)
                    x = n_entries
                    n_entries += 1
                    ea[x], eb[x], eva[x], evb[x] = lo, hi, ver[lo], ver[hi]
                    size = _heap_push(heap, hkey, size, ea, eb, x, d)
            c = nxt[c]
        stamp += 1
    # compact: live triangles in order, vertices on them in order
    used = np.zeros(n, dtype=np.bool_)
    nt = 0
    for t in range(m):
        if alive_t[t]:
            nt += 1
            for j in range(3):
                used[F[t, j]] = True
    new = np.full(n, -1, dtype=np.int64)
    nv = 0
    for v in range(n):
        if used[v]:
            new[v] = nv
            nv += 1
    Vo = np.empty((nv, 3))
    for v in range(n):
        if used[v]:
            for j in range(3):
                Vo[new[v], j] = V[v, j]
    Fo = np.empty((nt, 3), dtype=np.int64)
    i = 0
    for t in range(m):
        if alive_t[t]:
            for j in range(3):
                Fo[i, j] = new[F[t, j]]
            i += 1
    return Vo, Fo, collapses
