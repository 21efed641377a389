"""Compiled (numba) loops for the trainee's small per-step work.

An environment step of the default trainee does two matrix products worth of arithmetic and then
hundreds of tiny array operations (peak picking over 31 × 441 cells, duplicate suppression of 10
boxes per view, the AP of 300 detections, the focal loss of 1,764 cells, Adam on 2,600 weights),
each costing numpy's per-call overhead more than its arithmetic. These loops do the same work in
one compiled call each (``numba.njit``, compiled on first use and cached on disk).

The training round's output layer (loss, its gradient and the backward pass to the hidden layer:
:func:`head_backward`), the AP pass's ReLU and objectness (:func:`relu_objectness`) and a labelled
view's targets (:func:`box_targets`) are compiled the same way, and so are the context block's
depthwise convolution, its taps' gradient and its residual ReLU (:func:`depthwise_conv`,
:func:`depthwise_tap_grads`, :func:`residual_relu`, :func:`relu_grad`; ``online_layers =
"all_synced"``, :mod:`perception.contexthead`); with 7 replay views a round's
numpy formulation spent more in small array operations than in its two matrix products. Their
references are torch's: autograd and the module's forward (``tests/perception/test_cellhead.py``).

Every kernel has a numpy reference in :mod:`perception.detector`, :mod:`perception.metrics` or
:mod:`perception.cellhead` and is tested against it (``tests/perception/test_kernels.py``): peaks,
boxes kept and AP are identical (the AP also against pycocotools); the loss gradient and Adam agree to
float rounding (the same formulas; ``exp``/``log`` may round the last bit differently).
"""
from __future__ import annotations

import numpy as np
from numba import njit

RECALL_THRESHOLDS = np.linspace(0.0, 1.0, 101)
EPS64 = float(np.spacing(1.0))
_REASSOC = {"reassoc", "contract"}
"""LLVM's fast-math flags for the kernels with dot products: sums may be reordered (so the loop runs in
SIMD lanes, as BLAS's do) and multiply-adds fused; NaN and infinity keep their meaning."""


@njit(cache=True)
def _insert_sorted(top: np.ndarray, idx: np.ndarray, n: int, v: float, c: int) -> int:
    """Insert value ``v`` of cell ``c`` into the descending list ``top``/``idx`` holding ``n``
    entries (capacity ``len(top)``), after any equal value; returns the new count."""
    k = top.shape[0]
    pos = min(n, k)
    while pos > 0 and top[pos - 1] < v:
        pos -= 1
    if pos >= k:
        return n
    for q in range(min(n, k - 1), pos, -1):
        top[q] = top[q - 1]
        idx[q] = idx[q - 1]
    top[pos] = v
    idx[pos] = c
    return min(n + 1, k)


@njit(cache=True)
def peak_topk(logits: np.ndarray, g: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Per view of ``logits`` float32 ``[B, g·g]``: the ``k`` best cells that are a maximum of
    their 3 × 3 neighbourhood (no neighbour larger), best first, ties by lower index; then, if a
    view has fewer peaks, its non-peak cells in index order. Returns the cells int64 ``[B, k]`` and
    their logits ``[B, k]`` (``-inf`` for non-peaks). A NaN logit, or a NaN beside a cell, is
    never a peak. As :func:`perception.detector.peak_cells` before its sigmoid."""
    n_views, n_cells = logits.shape
    idx = np.zeros((n_views, k), np.int64)
    top = np.full((n_views, k), -np.inf, np.float32)
    rows = np.empty((g, g), np.float32)          # 3-wide maximum along each row
    is_peak = np.zeros(n_cells, np.bool_)
    lv = np.empty(n_cells, np.float32)
    for b in range(n_views):
        for c in range(n_cells):
            x = logits[b, c]
            lv[c] = np.inf if x != x else x          # a NaN blocks its neighbours, as numpy's maximum
        for i in range(g):
            base = i * g
            for j in range(g):
                m = lv[base + j]
                if j > 0:
                    m = max(m, lv[base + j - 1])
                if j < g - 1:
                    m = max(m, lv[base + j + 1])
                rows[i, j] = m
        n = 0
        is_peak[:] = False
        for i in range(g):
            for j in range(g):
                c = i * g + j
                v = logits[b, c]
                if v < rows[i, j] or (i > 0 and v < rows[i - 1, j]) or (i < g - 1 and v < rows[i + 1, j]) or v != v:
                    continue
                is_peak[c] = True
                n = _insert_sorted(top[b], idx[b], n, v, c)
        c = 0
        while n < k and c < n_cells:           # fewer peaks than k: pad with non-peaks in order
            if not is_peak[c]:
                idx[b, n] = c
                top[b, n] = -np.inf
                n += 1
            c += 1
    return idx, top


@njit(cache=True)
def suppress_duplicates(boxes: np.ndarray, scores: np.ndarray, max_iou: float, max_containment: float) -> np.ndarray:
    """Greedy duplicate suppression per view, as :func:`perception.detector.suppress_duplicates`
    (float32 arithmetic, the same comparisons without divisions). Returns the new scores."""
    n_views, k = scores.shape
    t_iou, t_in, eps = np.float32(max_iou), np.float32(max_containment), np.float32(1e-9)
    out = scores.copy()
    for b in range(n_views):
        for i in range(k):
            if not out[b, i] > 0:
                continue
            ax1, ay1, ax2, ay2 = boxes[b, i, 0], boxes[b, i, 1], boxes[b, i, 2], boxes[b, i, 3]
            area_i = (ax2 - ax1) * (ay2 - ay1)
            for j in range(i + 1, k):
                if not out[b, j] > 0:
                    continue
                bx1, by1, bx2, by2 = boxes[b, j, 0], boxes[b, j, 1], boxes[b, j, 2], boxes[b, j, 3]
                iw = max(min(ax2, bx2) - max(ax1, bx1), np.float32(0.0))
                ih = max(min(ay2, by2) - max(ay1, by1), np.float32(0.0))
                inter = iw * ih
                area_j = (bx2 - bx1) * (by2 - by1)
                union = area_i + area_j - inter
                if inter > t_iou * max(union, eps) or inter > t_in * max(area_j, eps):
                    out[b, j] = np.float32(0.0)
    return out


@njit(cache=True)
def average_precision_presorted(boxes: np.ndarray, scores: np.ndarray, gt: np.ndarray, max_dets: int,
                                iou_threshold: float) -> tuple[np.ndarray, int]:
    """AP@``iou_threshold`` from the detector's slots (``boxes`` float64 ``[V, K, 4]``, ``scores``
    ``[V, K]``, a score ≤ 0 an empty slot, each view's non-empty slots best first) against ``gt``
    float64 ``[V, 4]`` (NaN rows: no subject), as :func:`perception.metrics.average_precision_dense`
    with ``presorted``. Returns ``(q, status)``: the interpolated precision at the 101 recall
    thresholds (AP is its mean, taken by numpy as the reference does) and status 0 ok, 1 a
    non-finite box or score, 2 an inverted box, 3 no ground truth (AP undefined)."""
    n_views, k = scores.shape
    q = np.zeros(len(RECALL_THRESHOLDS), np.float64)
    n_gt = 0
    for v in range(n_views):
        if not (gt[v, 0] != gt[v, 0] or gt[v, 1] != gt[v, 1] or gt[v, 2] != gt[v, 2] or gt[v, 3] != gt[v, 3]):
            n_gt += 1
    s = np.empty(n_views * k, np.float64)
    tp = np.zeros(n_views * k, np.bool_)
    n = 0
    for v in range(n_views):
        has_gt = not (gt[v, 0] != gt[v, 0] or gt[v, 1] != gt[v, 1] or gt[v, 2] != gt[v, 2] or gt[v, 3] != gt[v, 3])
        matched = False
        rank = 0
        for i in range(k):
            sc = np.float64(scores[v, i])
            x1, y1 = np.float64(boxes[v, i, 0]), np.float64(boxes[v, i, 1])
            x2, y2 = np.float64(boxes[v, i, 2]), np.float64(boxes[v, i, 3])
            if not (np.isfinite(sc) and np.isfinite(x1) and np.isfinite(y1) and np.isfinite(x2) and np.isfinite(y2)):
                return q, 1
            if not sc > 0.0:
                continue
            if x2 < x1 or y2 < y1:
                return q, 2
            rank += 1
            if rank > max_dets:                # COCO keeps each view's max_dets best
                continue
            hit = False
            if has_gt and not matched:
                gx1, gy1, gx2, gy2 = gt[v, 0], gt[v, 1], gt[v, 2], gt[v, 3]
                iw = max(min(x2, gx2) - max(x1, gx1), 0.0)
                ih = max(min(y2, gy2) - max(y1, gy1), 0.0)
                inter = iw * ih
                union = (x2 - x1) * (y2 - y1) + (gx2 - gx1) * (gy2 - gy1) - inter
                iou = inter / union if union > 0.0 else 0.0
                if iou >= iou_threshold:
                    hit = True
                    matched = True
            s[n] = sc
            tp[n] = hit
            n += 1
    if n_gt == 0:
        return q, 3
    if n == 0:
        return q, 0
    order = np.argsort(-s[:n], kind="mergesort")
    precision = np.empty(n, np.float64)
    recall = np.empty(n, np.float64)
    tps, fps = 0.0, 0.0
    for u in range(n):
        if tp[order[u]]:
            tps += 1.0
        else:
            fps += 1.0
        recall[u] = tps / n_gt
        precision[u] = tps / (tps + fps + EPS64)
    for u in range(n - 2, -1, -1):
        if precision[u + 1] > precision[u]:
            precision[u] = precision[u + 1]
    inds = np.searchsorted(recall, RECALL_THRESHOLDS)
    for r in range(len(inds)):
        if inds[r] < n:
            q[r] = precision[inds[r]]
    return q, 0


@njit(cache=True)
def focal_loss_grad(logit: np.ndarray, heat: np.ndarray, neg_weight: np.ndarray, n_obj: float) -> tuple[float, np.ndarray]:
    """CenterNet's penalty-reduced focal loss (α = 2, β = 4) over cells and its derivative per
    logit, both divided by ``n_obj``; ``neg_weight`` multiplies the negative terms (ones for none).
    The formulas of :meth:`perception.cellhead.CellHead.loss_and_grads`."""
    n = logit.shape[0]
    grad = np.empty(n, np.float32)
    loss = 0.0
    one, two = np.float32(1.0), np.float32(2.0)
    for c in range(n):
        x = logit[c]
        p = one / (one + np.exp(-x))
        q = one - p
        soft = np.log1p(np.exp(-abs(x)))
        log_p = -(max(-x, np.float32(0.0)) + soft)      # log σ(x), stably
        log_q = -(max(x, np.float32(0.0)) + soft)       # log σ(−x)
        if heat[c] >= one:
            loss -= q * q * log_p
            grad[c] = -q * q * (q - two * p * log_p) / n_obj
        else:
            w = (one - heat[c]) ** 4 * neg_weight[c]
            loss -= w * p * p * log_q
            grad[c] = w * p * p * (p - two * q * log_q) / n_obj
    return loss / n_obj, grad


@njit(cache=True)
def adam_update(p: np.ndarray, g: np.ndarray, m: np.ndarray, v: np.ndarray, step_size: float, c2_sqrt: float,
                beta1: float, one_minus_beta1: float, beta2: float, one_minus_beta2: float, eps: float) -> None:
    """One Adam step in place on flat float32 arrays (``m``, ``v`` the moments):
    ``m ← β₁m + (1 − β₁)g``, ``v ← β₂v + (1 − β₂)g²``, ``p ← p − step_size · m / (√v / c2_sqrt + eps)``,
    torch.optim.Adam's formula; every constant is rounded to float32 first, as numpy would."""
    b1, c1 = np.float32(beta1), np.float32(one_minus_beta1)
    b2, c2 = np.float32(beta2), np.float32(one_minus_beta2)
    s, r, e = np.float32(step_size), np.float32(c2_sqrt), np.float32(eps)
    for i in range(p.shape[0]):
        m[i] = m[i] * b1 + c1 * g[i]
        v[i] = v[i] * b2 + c2 * g[i] * g[i]
        p[i] -= s * m[i] / (np.sqrt(v[i]) / r + e)


@njit(cache=True, fastmath=_REASSOC)
def head_backward(h: np.ndarray, logits: np.ndarray, w2: np.ndarray, b2: np.ndarray, heat: np.ndarray,
                  neg_weight: np.ndarray, n_obj: float, reg_rows: np.ndarray, reg: np.ndarray, reg_weight: float):
    """The online head's loss and its backward pass through the output layer, in one pass over the
    cells. From the hidden activations ``h`` float32 ``[N, H]`` (after the ReLU), their objectness
    ``logits`` ``[N]`` and the output layer ``w2`` ``[5, H]``, ``b2`` ``[5]``: the loss of
    :meth:`perception.cellhead.CellHead.loss_and_grads` (the focal loss of :func:`focal_loss_grad`
    on the logits, plus ``reg_weight`` times the L1 loss of outputs 1–4 at the rows ``reg_rows``
    against ``reg`` ``[n, 4]``, averaged over the ``n`` samples), the gradient at each logit
    ``[N]``, at each regression sample's outputs 1–4 ``[n, 4]``, and at the hidden layer's
    pre-activations ``[N, H]`` (0 where ``h`` is 0). The caller takes the output layer's gradient
    from the first two with two small matrix products. The numpy formulation it replaces built the
    outputs and their gradient for all ``N`` rows (``tests/perception/test_cellhead.py`` checks the
    result against torch's autograd)."""
    n, hd = h.shape
    n_out = w2.shape[0]
    zero = np.float32(0.0)
    loss, d_logit = focal_loss_grad(logits, heat, neg_weight, n_obj)
    d_h = np.empty((n, hd), np.float32)
    w0 = w2[0]
    for i in range(n):
        g = d_logit[i]
        for c in range(hd):
            d_h[i, c] = g * w0[c] if h[i, c] > zero else zero
    n_reg = reg_rows.shape[0]
    d_reg = np.zeros((n_reg, n_out - 1), np.float32)
    if n_reg:
        scale = np.float32(reg_weight / n_reg)
        loss_reg = 0.0
        for k in range(n_reg):
            r = reg_rows[k]
            for j in range(n_out - 1):
                o = np.float32(0.0)
                for c in range(hd):
                    o += h[r, c] * w2[j + 1, c]
                diff = o + b2[j + 1] - reg[k, j]
                loss_reg += abs(diff)
                d_reg[k, j] = scale if diff > zero else (-scale if diff < zero else zero)
            for c in range(hd):
                if h[r, c] > zero:
                    for j in range(n_out - 1):
                        d_h[r, c] += d_reg[k, j] * w2[j + 1, c]
        loss += reg_weight * loss_reg / n_reg
    return loss, d_logit, d_reg, d_h


@njit(cache=True, fastmath=_REASSOC)
def relu_objectness(h: np.ndarray, w: np.ndarray, b: float) -> np.ndarray:
    """The objectness logit of each row of the hidden layer's pre-activations ``h`` float32
    ``[N, H]``: ``relu(h) · w + b``, in one pass over ``h`` (left as it is)."""
    n, hd = h.shape
    out = np.empty(n, np.float32)
    zero = np.float32(0.0)
    for i in range(n):
        s = np.float32(0.0)
        for c in range(hd):
            s += max(h[i, c], zero) * w[c]
        out[i] = s + np.float32(b)
    return out


@njit(cache=True)
def box_targets(x1: float, y1: float, x2: float, y2: float, g: int, stride: float, reg_radius: int):
    """One view's training targets for one box (pixels), as
    :func:`perception.detector.make_targets_numpy` makes them for a batch of one: the Gaussian heat
    float32 ``[g·g]`` (1 at the centre cell), the flat cell of each regression sample int64 ``[n]``
    (the centre's neighbourhood within ``reg_radius`` cells, row-major) and its targets float32
    ``[n, 4]`` (offset x, y of the centre from the cell's; log width, height; in cells). The same
    float64 arithmetic rounded to float32 at the end, in one call instead of ~40 numpy ones."""
    s = np.float64(stride)
    w, h = (x2 - x1) / s, (y2 - y1) / s
    cx, cy = (x1 + x2) / (2.0 * s), (y1 + y2) / (2.0 * s)
    sigma = max(0.5, min(w, h) / 3.0)
    two_var = 2.0 * sigma * sigma
    heat = np.empty(g * g, np.float32)
    for i in range(g):
        dy = (i + 0.5) - cy
        for j in range(g):
            dx = (j + 0.5) - cx
            heat[i * g + j] = np.float32(np.exp(-(dx * dx + dy * dy) / two_var))
    ci, cj = min(int(cy), g - 1), min(int(cx), g - 1)
    heat[ci * g + cj] = np.float32(1.0)
    lw, lh = np.log(max(w, 1e-3)), np.log(max(h, 1e-3))
    r0, r1 = max(ci - reg_radius, 0), min(ci + reg_radius, g - 1)
    c0, c1 = max(cj - reg_radius, 0), min(cj + reg_radius, g - 1)
    n = (r1 - r0 + 1) * (c1 - c0 + 1)
    cells = np.empty(n, np.int64)
    reg = np.empty((n, 4), np.float32)
    k = 0
    for r in range(r0, r1 + 1):
        for c in range(c0, c1 + 1):
            cells[k] = r * g + c
            reg[k, 0] = np.float32(cx - (c + 0.5))
            reg[k, 1] = np.float32(cy - (r + 0.5))
            reg[k, 2] = np.float32(lw)
            reg[k, 3] = np.float32(lh)
            k += 1
    return heat, cells, reg


@njit(cache=True, fastmath=_REASSOC)
def depthwise_tap_grads(d_u: np.ndarray, f: np.ndarray, dilation: int) -> np.ndarray:
    """The gradient of a depthwise 3 × 3 convolution's taps (dilation ``dilation``, zero padding of
    the same width, torch's cross-correlation) from the gradient at its output ``d_u`` float32
    ``[B, G, G, C]`` and its input ``f`` ``[B, G, G, C]``: ``[C, 9]``, tap ``3p + q`` summing
    ``d_u[b, i, j, c] · f[b, i + (p − 1)d, j + (q − 1)d, c]`` over the cells where the shifted one
    lies inside the map (:meth:`perception.contexthead.ContextBlock.backward`; torch's autograd is
    the reference, ``tests/perception/test_contexthead.py``)."""
    nb, g, _, c = d_u.shape
    acc = np.zeros((9, c), np.float32)
    for p in range(3):
        di = (p - 1) * dilation
        for q in range(3):
            dj = (q - 1) * dilation
            k = 3 * p + q
            for b in range(nb):
                for i in range(max(0, -di), min(g, g - di)):
                    for j in range(max(0, -dj), min(g, g - dj)):
                        for ch in range(c):
                            acc[k, ch] += d_u[b, i, j, ch] * f[b, i + di, j + dj, ch]
    return acc.T.copy()


@njit(cache=True, fastmath=_REASSOC)
def depthwise_conv(f: np.ndarray, taps: np.ndarray, bias: np.ndarray, dilation: int, out: np.ndarray) -> None:
    """A depthwise 3 × 3 convolution of dilation ``dilation`` with zero padding of the same width
    (torch's ``conv2d(..., groups=C)``, a cross-correlation) on ``f`` float32 ``[B, G, G, C]``
    (channels last) with ``taps`` ``[C, 9]`` (tap ``3p + q`` reads ``f`` shifted by
    ``((p − 1)d, (q − 1)d)``) and ``bias`` ``[C]``, into ``out`` ``[B, G, G, C]``. Each output
    sums its taps in the same order whatever ``B``, so a view's result does not depend on the batch."""
    nb, g, _, c = f.shape
    tt = np.ascontiguousarray(taps.T)               # [9, C]: each tap's channels contiguous
    acc = np.empty(c, np.float32)
    for b in range(nb):
        for i in range(g):
            for j in range(g):
                for ch in range(c):
                    acc[ch] = bias[ch]
                for p in range(3):
                    ii = i + (p - 1) * dilation
                    if 0 <= ii < g:
                        for q in range(3):
                            jj = j + (q - 1) * dilation
                            if 0 <= jj < g:
                                k = 3 * p + q
                                for ch in range(c):
                                    acc[ch] += tt[k, ch] * f[b, ii, jj, ch]
                for ch in range(c):
                    out[b, i, j, ch] = acc[ch]


@njit(cache=True)
def residual_relu(pre: np.ndarray, f: np.ndarray, out: np.ndarray) -> None:
    """``out[:, :C] = max(pre + f, 0)`` and ``out[:, C] = 1`` for ``pre``, ``f`` float32 ``[N, C]``
    and ``out`` ``[N, C + 1]``: the context block's residual and ReLU in the per-cell layers'
    layout (:func:`perception.cellhead.with_ones`), in one pass."""
    n, c = pre.shape
    zero = np.float32(0.0)
    for r in range(n):
        for ch in range(c):
            out[r, ch] = max(pre[r, ch] + f[r, ch], zero)
        out[r, c] = np.float32(1.0)


@njit(cache=True)
def relu_grad(d_x: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The gradient at a ReLU's input from ``d_x`` ``[N, C]`` at its output ``x`` ``[N, ≥ C]``:
    ``d_x`` where ``x > 0``, else 0."""
    n, c = d_x.shape
    g = np.empty((n, c), np.float32)
    zero = np.float32(0.0)
    for r in range(n):
        for ch in range(c):
            g[r, ch] = d_x[r, ch] if x[r, ch] > zero else zero
    return g
