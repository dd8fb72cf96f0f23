"""Carry contact history across neighbour-list rebuilds (DESIGN.md §3: merge on the sorted key).

Both lists are sorted lexicographically by (i, j) (broadphase guarantees it), so one merge pass
copies the history row of every pair present in both; new pairs start with zeros (no tangential
spring, no warm start). Pairs that dropped out lose their history, as they must: their bounding
spheres are apart by more than the skin.
"""

from polysq_cli.kernels._jit import jit


@jit
def carry_history(old_i, old_j, old_hist, new_i, new_j, new_hist):
    """Copy history rows from the old pair list to the new one.

    Parameters
    ----------
    old_i, old_j : (C0,) int64, previous pairs, i < j, sorted by (i, j).
    old_hist : (C0, H) float64, their history.
    new_i, new_j : (C1,) int64, new pairs, sorted by (i, j).
    new_hist : (C1, H) float64, written: the carried rows, zeros for new pairs.

    Returns
    -------
    int, number of rows carried over.
    """
    H = new_hist.shape[1]
    a = 0
    carried = 0
    for b in range(new_i.shape[0]):
        bi = new_i[b]
        bj = new_j[b]
        while a < old_i.shape[0] and (old_i[a] < bi or (old_i[a] == bi and old_j[a] < bj)):
            a += 1
        if a < old_i.shape[0] and old_i[a] == bi and old_j[a] == bj:
            for h in range(H):
                new_hist[b, h] = old_hist[a, h]
            carried += 1
        else:
            for h in range(H):
                new_hist[b, h] = 0.0
    return carried
