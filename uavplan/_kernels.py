"""Compiled (numba) forms of the planners' hot loops, bit for bit the numpy code they replace.

Imported only through ``uavplan.kernels`` (which falls back to the numpy code when numba is
missing or ``UAVPLAN_KERNELS=0``). Every float operation is the one the numpy reference does,
in the same order: cumulative sums run left to right as ``np.cumsum`` does, and sums over the
nodes use ``_pairwise`` (numpy's pairwise summation of ``np.add.reduce`` along a contiguous
axis). No ``fastmath``: no reassociation, no fused multiply-add. tests/test_kernels.py holds
every kernel to its numpy reference.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# numpy's PW_BLOCKSIZE: sums over at most this many nodes are one block (the kernels' limit on m).
MAX_TERMS = 128


@njit(cache=True)
def _pairwise(a, lo, n):  # pragma: no cover - compiled
    """numpy's ``pairwise_sum`` of a[lo : lo + n] for n <= 128 (loops_utils.h: below 8 terms one
    running sum, else 8 interleaved accumulators; longer arrays, which numpy splits in halves, are
    left to the numpy code: ``MAX_TERMS``)."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0 = a[lo]
    r1 = a[lo + 1]
    r2 = a[lo + 2]
    r3 = a[lo + 3]
    r4 = a[lo + 4]
    r5 = a[lo + 5]
    r6 = a[lo + 6]
    r7 = a[lo + 7]
    i = 8
    stop = n - n % 8
    while i < stop:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True)
def _row_sum(a, n):  # pragma: no cover - compiled
    """``np.add.reduce`` of a[:n] along a contiguous axis: the identity 0 plus the pairwise sum."""
    return 0.0 + _pairwise(a, 0, n)


@njit(cache=True)
def search_costs(
    paths, dt, period, deadline, t_is0, swap, beta, gamma1, gamma2, full, endurance, tol, slack, offset
):  # pragma: no cover - compiled
    """``evaluate.search_costs`` (numpy: ``_core``, ``_overdue_lower_bound``, ``_compose``):
    (cost, exact, S, C) of every row; ``endurance`` NaN means none."""
    P, K = paths.shape
    m = len(period)
    cost = np.empty(P)
    exact = np.empty(P, dtype=np.bool_)
    S_out = np.empty(P)
    C_out = np.empty(P)
    t = np.empty(K)
    first = np.empty(m + 1)
    last = np.empty(m + 1)
    R = np.empty(m + 1)
    seen = np.zeros(m + 1, dtype=np.bool_)
    V = np.empty(m)
    dev = np.empty(m)
    tol_dl = deadline + tol
    for r in range(P):
        t[0] = 0.0
        t[1] = dt[r, 0]
        for k in range(1, K - 1):
            t[k + 1] = t[k] + dt[r, k]
        S = t[K - 1]
        loop = S + swap
        seen[:] = False
        for k in range(1, K - 1):
            j = paths[r, k]
            if j < 1 or j > m:
                raise ValueError("search_costs: an interior step holds the base or an unknown node")
            tk = t[k]
            if seen[j]:
                g = tk - last[j]
                if g > R[j]:
                    R[j] = g
            else:
                seen[j] = True
                first[j] = tk
                R[j] = -np.inf
            last[j] = tk
        late = False
        for j in range(m):
            if not seen[j + 1]:
                raise ValueError("search_costs: a path does not visit every node")
            wrap = (first[j + 1] + loop) - last[j + 1]
            if wrap > R[j + 1]:
                R[j + 1] = wrap
            fK = S - last[j + 1]
            V[j] = ((period[j] - fK) - swap) / t_is0[j]
            if R[j + 1] > tol_dl[j]:
                late = True
        vbar = _row_sum(V, m) / m
        for j in range(m):
            d = V[j] - vbar
            dev[j] = d * d
        var = _row_sum(dev, m) / m
        denom = vbar + beta * var
        C = m / denom if denom > 0 else np.inf
        W = 0.0
        if late:
            for j in range(m):
                x = (R[j + 1] - deadline[j]) - slack
                dev[j] = x if x > 0.0 else 0.0
            W = _row_sum(dev, m)
        fly = gamma1 * S + gamma2 * W
        J = C + fly if full else fly
        c = J if np.isfinite(J) else offset + fly
        if not np.isnan(endurance):
            over = S - endurance
            c = c + gamma2 * (over if over > 0.0 else 0.0)
        cost[r] = c
        exact[r] = not late
        S_out[r] = S
        C_out[r] = C
    return cost, exact, S_out, C_out


@njit(cache=True)
def _overdue_row(path, dtr, swap, deadline, t2, dl_last, acc):  # pragma: no cover - compiled
    """W of one path (``evaluate._overdue_penalty_loop`` for one row)."""
    K = len(path)
    m = len(deadline)
    t2[0] = 0.0
    t2[1] = dtr[0]
    for k in range(1, K - 1):
        t2[k + 1] = t2[k] + dtr[k]
    t2[K] = t2[K - 1] + swap
    for k in range(K - 1):
        t2[K + 1 + k] = t2[K + k] + dtr[k]
    for j in range(m):
        dl_last[j] = deadline[j]
        acc[j] = 0.0
    for k in range(1, 2 * K):
        tk = t2[k]
        for j in range(m):
            x = tk - dl_last[j]
            if x > 0.0:
                acc[j] += x
        node = path[k] if k < K else path[k - K]
        if node != 0:
            dl_last[node - 1] = deadline[node - 1] + tk
    return _row_sum(acc, m)


@njit(cache=True)
def _resolve_row(
    r, paths, dt, cost, exact, S, C, swap, deadline, gamma1, gamma2, full, endurance, offset, t2, dl_last, acc
):  # pragma: no cover
    """Row r's W, then its exact cost (``_compose``), in place."""
    W = _overdue_row(paths[r], dt[r], swap, deadline, t2, dl_last, acc)
    fly = gamma1 * S[r] + gamma2 * W
    J = C[r] + fly if full else fly
    c = J if np.isfinite(J) else offset + fly
    if not np.isnan(endurance):
        over = S[r] - endurance
        c = c + gamma2 * (over if over > 0.0 else 0.0)
    cost[r] = c
    exact[r] = True


@njit(cache=True)
def resolve(paths, dt, rows, cost, exact, S, C, swap, deadline, gamma1, gamma2, full, endurance, offset):  # pragma: no cover
    """``SearchCosts.resolve`` for the given rows (in place): W, then the exact cost."""
    K = paths.shape[1]
    m = len(deadline)
    t2 = np.empty(2 * K)
    dl_last = np.empty(m)
    acc = np.empty(m)
    for i in range(len(rows)):
        r = rows[i]
        if not exact[r]:
            _resolve_row(
                r, paths, dt, cost, exact, S, C, swap, deadline, gamma1, gamma2, full, endurance, offset, t2, dl_last, acc
            )


@njit(cache=True)
def resolve_min(
    groups, paths, dt, cost, exact, S, C, swap, deadline, gamma1, gamma2, full, endurance, offset
):  # pragma: no cover
    """``aciga.resolve_min``: per group (row of ``groups``) the index of its cheapest member, as
    ``np.argmin`` of the exact costs; members that could be cheapest are resolved first, round by
    round as the numpy code does (rows in place)."""
    G, n = groups.shape
    K = paths.shape[1]
    m = len(deadline)
    t2 = np.empty(2 * K)
    dl_last = np.empty(m)
    acc = np.empty(m)
    out = np.empty(G, dtype=np.int64)
    for g in range(G):
        while True:
            emin = np.inf
            anyex = False
            for i in range(n):
                r = groups[g, i]
                if exact[r]:
                    anyex = True
                    if cost[r] < emin:
                        emin = cost[r]
            todo = False
            if not anyex:  # no exact member: the smallest bound first
                b = 0
                for i in range(1, n):
                    if cost[groups[g, i]] < cost[groups[g, b]]:
                        b = i
                r = groups[g, b]
                _resolve_row(
                    r, paths, dt, cost, exact, S, C, swap, deadline, gamma1, gamma2, full, endurance, offset, t2, dl_last, acc
                )
                todo = True
            else:
                for i in range(n):
                    r = groups[g, i]
                    if not exact[r] and cost[r] <= emin:
                        _resolve_row(
                            r,
                            paths,
                            dt,
                            cost,
                            exact,
                            S,
                            C,
                            swap,
                            deadline,
                            gamma1,
                            gamma2,
                            full,
                            endurance,
                            offset,
                            t2,
                            dl_last,
                            acc,
                        )
                        todo = True
            if not todo:
                break
        b = -1
        best = np.inf
        for i in range(n):
            r = groups[g, i]
            if exact[r] and (b < 0 or cost[r] < best):
                b = i
                best = cost[r]
        out[g] = b
    return out


@njit(cache=True)
def improves(
    paths, dt, cost, exact, S, C, best_cost, swap, deadline, gamma1, gamma2, full, endurance, offset
):  # pragma: no cover
    """``aciga._improves``: the first row of least exact cost when it is below ``best_cost``, else -1."""
    P, K = paths.shape
    m = len(deadline)
    thr = best_cost
    for r in range(P):
        if exact[r] and cost[r] < thr:
            thr = cost[r]
    t2 = np.empty(2 * K)
    dl_last = np.empty(m)
    acc = np.empty(m)
    for r in range(P):
        if not exact[r] and cost[r] <= thr:
            _resolve_row(
                r, paths, dt, cost, exact, S, C, swap, deadline, gamma1, gamma2, full, endurance, offset, t2, dl_last, acc
            )
    b = -1
    for r in range(P):
        if exact[r] and (b < 0 or cost[r] < cost[b]):
            b = r
    return b if b >= 0 and cost[b] < best_cost else -1


# --------------------------------------------------------------------------- mutations (aciga)
# The random draws stay in numpy (``aciga._offspring_kernels``), in the order and sizes of
# ``aciga.offspring``; so does ``np.argpartition``. These kernels do the index work between them.

FLIP = 0
SWAP = 1
SLIDE = 2


@njit(cache=True)
def _src(op, i, j, p):  # pragma: no cover - compiled
    """The parent step that step p of the child takes (aciga._flip_src, _swap_src, _slide_src)."""
    if op == FLIP:
        return i + j - p if i <= p <= j else p
    if op == SWAP:
        return j if p == i else (i if p == j else p)
    if i <= p < j:
        return p + 1
    return i if p == j else p


@njit(cache=True)
def reorder_try(t0, out, todo, a, b, op):  # pragma: no cover - compiled
    """One round of ``aciga.reorder`` for rows ``todo`` of ``t0`` with the draws ``a``, ``b`` of
    ``_two_points``: valid children go to ``out``; returns the rows to redraw."""
    K = t0.shape[1]
    kid = np.empty(K, dtype=t0.dtype)
    bad = np.empty(len(todo), dtype=np.int64)
    nb = 0
    for r in range(len(todo)):
        row = todo[r]
        bb = b[r] + 1 if b[r] >= a[r] else b[r]
        i = min(a[r], bb)
        j = max(a[r], bb)
        ok = True
        for p in range(K):
            kid[p] = t0[row, _src(op, i, j, p)]
            if p and kid[p] == kid[p - 1]:
                ok = False
        if ok:
            out[row, :] = kid
        else:
            bad[nb] = row
            nb += 1
    return bad[:nb]


@njit(cache=True)
def _repeated(row, m, counts):  # pragma: no cover - compiled
    """counts[j] = visits of node j in the interior of ``row``; True when some node repeats."""
    counts[:] = 0
    for p in range(1, len(row) - 1):
        counts[row[p]] += 1
    for j in range(1, m + 1):
        if counts[j] >= 2:
            return True
    return False


@njit(cache=True)
def _masked_argmax(keys, r, row, counts):  # pragma: no cover - compiled
    """``np.argmax`` of keys[r] with the steps whose node does not repeat set to -1."""
    best = keys[r, 0] if counts[row[1]] >= 2 else -1.0
    pos = 0
    for p in range(1, keys.shape[1]):
        k = keys[r, p] if counts[row[p + 1]] >= 2 else -1.0
        if k > best:
            best = k
            pos = p
    return pos


@njit(cache=True)
def _detour(leg, prev, nxt, out, r):  # pragma: no cover - compiled
    """out[r, c] = leg[prev, c + 1] + leg[c + 1, nxt] (aciga._near_node)."""
    for c in range(out.shape[1]):
        out[r, c] = leg[prev, c + 1] + leg[c + 1, nxt]


@njit(cache=True)
def reassign_a(t0, rows, keys, m, leg):  # pragma: no cover - compiled
    """``aciga.reassign`` up to the guided pick: per row the step ``pos`` (interior index), whether
    the row repeats a node, and the detours (n, m) with the old node excluded."""
    n = len(rows)
    counts = np.zeros(m + 1, dtype=np.int64)
    pos = np.empty(n, dtype=np.int64)
    rep = np.empty(n, dtype=np.bool_)
    detour = np.empty((n, m))
    for r in range(n):
        row = t0[rows[r]]
        rep[r] = _repeated(row, m, counts)
        p = _masked_argmax(keys, r, row, counts)
        pos[r] = p
        _detour(leg, row[p], row[p + 2], detour, r)
        detour[r, row[p + 1] - 1] = np.inf
    return pos, rep, detour


@njit(cache=True)
def reassign_c(t0, rows, pos, rep, detour, best, k, child, changed):  # pragma: no cover - compiled
    """``aciga.reassign`` from the pick on: rows that change get their child in ``child`` and
    ``changed`` set."""
    for r in range(len(rows)):
        pick = best[r, k[r]]
        if rep[r] and np.isfinite(detour[r, pick]):
            row = rows[r]
            child[row, :] = t0[row]
            child[row, pos[r] + 1] = pick + 1
            changed[row] = True


@njit(cache=True)
def reinsert_rows(t0, rows, m):  # pragma: no cover - compiled
    """The rows of ``rows`` that repeat a node (where ``aciga.reinsert`` can apply)."""
    counts = np.zeros(m + 1, dtype=np.int64)
    out = np.empty(len(rows), dtype=np.int64)
    n = 0
    for r in range(len(rows)):
        if _repeated(t0[rows[r]], m, counts):
            out[n] = rows[r]
            n += 1
    return out[:n]


@njit(cache=True)
def reinsert_a(t0, todo, keys, jdraw, table, m, leg):  # pragma: no cover - compiled
    """One round of ``aciga.reinsert`` up to the guided pick: the children with the inserted slot
    still holding its placeholder (n, K) and the detours between the slot's neighbours (n, m)."""
    n = len(todo)
    K = t0.shape[1]
    L = K - 2
    counts = np.zeros(m + 1, dtype=np.int64)
    full = np.zeros((n, K), dtype=t0.dtype)
    detour = np.empty((n, m))
    for r in range(n):
        row = t0[todo[r]]
        _repeated(row, m, counts)
        i = _masked_argmax(keys, r, row, counts)
        jj = jdraw[r]
        src = table[i * L + jj]
        for p in range(L):
            full[r, p + 1] = row[src[p]]
        _detour(leg, full[r, jj], full[r, jj + 2], detour, r)
    return full, detour


@njit(cache=True)
def reinsert_c(t0, todo, full, jdraw, best, k, child, changed):  # pragma: no cover - compiled
    """One round of ``aciga.reinsert`` from the pick on: valid children that differ from their
    parent go to ``child`` (``changed`` set); returns the rows to redraw."""
    K = t0.shape[1]
    bad = np.empty(len(todo), dtype=np.int64)
    nb = 0
    for r in range(len(todo)):
        row = todo[r]
        full[r, jdraw[r] + 1] = best[r, k[r]] + 1
        ok = True
        same = True
        for p in range(K):
            if p and full[r, p] == full[r, p - 1]:
                ok = False
            if full[r, p] != t0[row, p]:
                same = False
        if ok and not same:
            child[row, :] = full[r]
            changed[row] = True
        else:
            bad[nb] = row
            nb += 1
    return bad[:nb]
