"""Bipartite matching, Dulmage-Mendelsohn diagnosis and Tarjan's strongly connected components.

Equations are rows, variables columns; ``inc[i]`` is the set of columns row ``i`` contains.
Everything is iterative (no recursion limit on large models).
"""
from __future__ import annotations


def augment(row: int, inc, allowed, match_col: dict, match_row: dict) -> bool:
    """Find an augmenting path from a free ``row`` through ``allowed`` columns; apply it."""
    seen = set()
    stack = [(row, iter(sorted(inc[row])))]
    parent = {}
    while stack:
        r, it = stack[-1]
        for c in it:
            if c in seen or not allowed(c):
                continue
            seen.add(c)
            if c not in match_col:
                # unwind the path
                while True:
                    prev = match_row.get(r)
                    match_col[c], match_row[r] = r, c
                    if r == row:
                        return True
                    c = prev
                    r = parent[r]
            parent[match_col[c]] = r
            stack.append((match_col[c], iter(sorted(inc[match_col[c]]))))
            break
        else:
            stack.pop()
    return False


def augment_from_column(col: int, col_inc, allowed_row, match_col: dict, match_row: dict) -> bool:
    """Augmenting path starting at a free column (``col_inc[c]`` = rows containing column c)."""
    return augment(col, col_inc, allowed_row, match_row, match_col)


def max_matching(inc, n_rows: int, allowed=lambda c: True):
    """Greedy + augmenting-path maximum matching. Returns (match_col, match_row)."""
    match_col, match_row = {}, {}
    for r in range(n_rows):
        augment(r, inc, allowed, match_col, match_row)
    return match_col, match_row


def dulmage_mendelsohn(inc, n_rows: int, cols, match_col, match_row):
    """Over- and under-determined parts of a non-perfect matching.

    Returns (over_rows, over_cols, under_rows, under_cols): the rows reachable from unmatched rows
    by alternating paths (too many equations for their variables) and the columns reachable from
    unmatched columns (too few equations).
    """
    col_inc = {c: set() for c in cols}
    for r in range(n_rows):
        for c in inc[r]:
            if c in col_inc:
                col_inc[c].add(r)
    over_r, over_c = set(), set()
    todo = [r for r in range(n_rows) if r not in match_row]
    while todo:
        r = todo.pop()
        if r in over_r:
            continue
        over_r.add(r)
        for c in inc[r]:
            if c in col_inc and c not in over_c:
                over_c.add(c)
                if c in match_col:
                    todo.append(match_col[c])
    under_r, under_c = set(), set()
    todo = [c for c in cols if c not in match_col]
    while todo:
        c = todo.pop()
        if c in under_c:
            continue
        under_c.add(c)
        for r in col_inc[c]:
            if r not in under_r:
                under_r.add(r)
                if r in match_row:
                    todo.append(match_row[r])
    return over_r, over_c, under_r, under_c


def tarjan(n: int, succ):
    """Strongly connected components of a digraph, each after every component it reaches."""
    index, low, on_stack = {}, {}, set()
    stack, out, counter = [], [], 0
    for root in range(n):
        if root in index:
            continue
        work = [(root, iter(succ[root]))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(succ[w])))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    out.append(comp)
    return out
