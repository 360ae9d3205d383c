"""The skeleton graph walk, compiled (numba): see :func:`gripflow.labelers.rope.skeleton.build_graph`.

``skeleton._build_graph_python`` is the reference it is tested against.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["skeleton_graph"]


@njit(cache=True)
def skeleton_graph(skel, offsets):
    """The graph of a one-pixel-wide skeleton as arrays (see :func:`gripflow.labelers.rope.skeleton.build_graph`).

    Returns
    -------
    rc : (K, 2) int64 pixel (row, col), row-major
    node_rc : (N, 2) float node positions (junction clusters, numbered by first pixel, then ends)
    pixels : (T,) int64 indices into ``rc``, the branches one after another
    offsets_out : (B + 1,) int64 where each branch starts in ``pixels``
    a, b : (B,) int64 the nodes each branch joins (-1: none)
    """
    h, w = skel.shape
    k_n = 0
    for i in range(h):
        for j in range(w):
            if skel[i, j]:
                k_n += 1
    rc = np.empty((k_n, 2), np.int64)
    index = np.full((h + 2, w + 2), -1, np.int64)
    k = 0
    for i in range(h):
        for j in range(w):
            if skel[i, j]:
                rc[k, 0], rc[k, 1] = i, j
                index[i + 1, j + 1] = k
                k += 1
    nbrs = np.full((k_n, 8), -1, np.int64)
    degree = np.zeros(k_n, np.int64)
    for p in range(k_n):
        for t in range(8):
            q = index[rc[p, 0] + 1 + offsets[t, 0], rc[p, 1] + 1 + offsets[t, 1]]
            if q >= 0:
                nbrs[p, degree[p]] = q
                degree[p] += 1
    node_of = np.full(k_n, -1, np.int64)
    node_rc = np.zeros((k_n + 1, 2))
    n_nodes = 0
    stack = np.empty(k_n, np.int64)
    for start in range(k_n):  # touching junction pixels (>= 3 neighbours) form one node
        if degree[start] >= 3 and node_of[start] < 0:
            node_of[start] = n_nodes
            top = 0
            stack[top] = start
            top += 1
            su = 0.0
            sv = 0.0
            m = 0
            while top > 0:
                top -= 1
                p = stack[top]
                su += rc[p, 0]
                sv += rc[p, 1]
                m += 1
                for t in range(degree[p]):
                    q = nbrs[p, t]
                    if degree[q] >= 3 and node_of[q] < 0:
                        node_of[q] = n_nodes
                        stack[top] = q
                        top += 1
            node_rc[n_nodes, 0], node_rc[n_nodes, 1] = su / m, sv / m
            n_nodes += 1
    for p in range(k_n):
        if degree[p] <= 1 and node_of[p] < 0:
            node_of[p] = n_nodes
            node_rc[n_nodes, 0], node_rc[n_nodes, 1] = rc[p, 0], rc[p, 1]
            n_nodes += 1
    visited = np.zeros(k_n, np.bool_)
    pixels = np.empty(2 * k_n + 16, np.int64)
    starts = [0]
    a_list = [0]
    b_list = [0]
    a_list.pop()
    b_list.pop()
    path = np.empty(k_n + 2, np.int64)
    used = 0
    closed = n_nodes == 0 and k_n > 0
    if closed:
        node_of[0] = 0
        node_rc[0, 0], node_rc[0, 1] = rc[0, 0], rc[0, 1]
        n_nodes = 1
    for p0 in range(k_n):
        node = node_of[p0]
        if node < 0:
            continue
        n_first = degree[p0]
        if closed:
            n_first = min(n_first, 1)
        for t in range(n_first):
            q0 = nbrs[p0, t]
            if not closed and (node_of[q0] == node or visited[q0]):
                continue
            if node_of[q0] >= 0 and not closed:
                if node < node_of[q0]:
                    pixels[used], pixels[used + 1] = p0, q0
                    used += 2
                    starts.append(used)
                    a_list.append(node)
                    b_list.append(node_of[q0])
                continue
            # walk from node pixel p0 through q0 until a node pixel (or a dead end)
            length = 2
            path[0], path[1] = p0, q0
            p = q0
            end_node = -1
            while node_of[p] < 0:
                visited[p] = True
                nxt = -1
                for s in range(degree[p]):
                    q = nbrs[p, s]
                    if q == path[length - 2]:
                        continue
                    if visited[q] and node_of[q] < 0:
                        continue
                    recent = False
                    for r in range(max(length - 3, 0), length):
                        if path[r] == q:
                            recent = True
                    if recent:
                        continue
                    nxt = q
                    break
                if nxt < 0:
                    break
                p = nxt
                path[length] = p
                length += 1
            if node_of[p] >= 0:
                end_node = node_of[p]
            if used + length > len(pixels):
                grown = np.empty(2 * (used + length), np.int64)
                grown[:used] = pixels[:used]
                pixels = grown
            pixels[used:used + length] = path[:length]
            used += length
            starts.append(used)
            a_list.append(node)
            b_list.append(end_node)
        if closed:
            break
    offsets_out = np.array(starts, np.int64)
    return rc, node_rc[:n_nodes].copy(), pixels[:used].copy(), offsets_out, np.array(a_list, np.int64), \
        np.array(b_list, np.int64)
