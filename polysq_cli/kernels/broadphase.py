"""Broad phase: Verlet neighbour list of bounding spheres on a uniform cell grid.

The paper uses bounding spheres as the first contact filter. Particle ``k`` has a bounding sphere
of centre ``centre[k]`` (the geometric origin of its shape, not the mass centre) and radius
``radius[k]``. Two active particles ``i < j`` are a candidate pair when

    |c_i - c_j| < r_i + r_j + skin,

evaluated as ``dx*dx + dy*dy + dz*dz < (r_i + r_j + skin)**2``. The list stays valid, meaning
it holds every pair whose bounding spheres overlap, until some active particle's centre has moved
more than ``skin / 2`` since the build or a particle was activated (``needs_rebuild``).

Polydispersity. Particles are ranked by (radius, index). Each pair is found once, by its
higher-ranked member, which looks only at partners of lower rank, that is of radius no larger
than its own. Such a partner lies within ``2 r_i + skin`` of ``c_i``, so particle ``i`` scans the
cells that meet the box of that half-width around its centre, clipped to the grid. The cell edge
is set from a typical radius (``cell_size_for``: ``2 median(r) + skin``), not from the largest
one. The many small particles then scan 8 to 27 cells holding one or two particles each, and a
large particle scans a block of cells whose volume is proportional to the space it can reach. The
work follows each particle's own reach. In a 1 mm scene with a few 6 mm bodies, cells sized from
r_max would hold (12.1 / 2.1)**3, about 190 times more particles, and every small particle would
pay for that (benchmarks/bench_broadphase.py: 3.5 times slower builds at N = 54k).

Grid. The domain is unbounded: the grid starts at the smallest active centre of each build.
Cells go into a bucket table ``cell_start`` of ``B + 1`` entries. When the bounding box has at
most ``B`` cells, the table is dense (bucket = linear cell index). Otherwise cells are hashed into
the largest power of two not above ``B`` buckets. Every occupant carries its cell key and a search
accepts only occupants of the cell it is looking at, so hash collisions cost time, never pairs.

Order. Each searcher's pairs land at a prefix-sum offset of the searchers' counts, and two
stable counting sorts (by ``j``, then by ``i``) order the list lexicographically. The result is
therefore identical on 1 or 16 threads. One search both counts and writes the pairs: each chunk
of searchers writes to its own share of the scratch rows, which are then copied to their
offsets; a second search writes them there only where a share overflowed (a 6000-sphere
hopper's build went 2.8 -> 1.7 ms on two threads, benchmarks/RESULTS.md). Pairs that involve
a particle deactivated after the build stay in the list until the next rebuild, so callers
mask them with ``active``.
"""

import math

import numba
import numpy as np

from polysq_cli.kernels._jit import jit

# A cell edge never drops below the grid's largest extent / 2**20, so cell coordinates stay below
# 2**20 per axis and the linear key below 2**61.
MAX_CELLS_PER_AXIS = 1 << 20


@jit(inline="always")
def _cell_coord(x, lo, inv_h, n):
    """Cell coordinate of the position ``x`` on one axis, clamped to ``[0, n - 1]``.

    Parameters
    ----------
    x, lo : float
        Position and grid origin on this axis, m.
    inv_h : float
        Inverse cell edge, 1/m.
    n : int
        Number of cells on this axis.
    """
    # Clamped as a float first, so that huge or infinite reaches never overflow the int cast.
    v = math.floor((x - lo) * inv_h)
    if v < 0.0:
        return 0
    if v > n - 1:
        return n - 1
    return np.int64(v)


@jit(inline="always")
def _cell_bucket(ix, iy, iz, key, dense, mask):
    """Bucket of cell ``(ix, iy, iz)`` whose linear key is ``key``.

    This is the key itself when the table is dense, and otherwise a spatial hash (Teschner et al.
    2003) masked to a power-of-two table.
    """
    if dense:
        return key
    return ((ix * 73856093) ^ (iy * 19349663) ^ (iz * 83492791)) & mask


@jit(inline="always")
def _scan_slots(t0, t1, key, i, ri, cx, cy, cz, skin, offset, limit, sorted_index, sorted_key,
                sorted_centre, sorted_radius, pair_i, pair_j):
    """Candidates of particle ``i`` among sorted slots ``t0 .. t1 - 1`` of lower rank.

    ``key >= 0`` keeps only the occupants of that cell (hashed buckets mix cells); ``key < 0``
    keeps all. The m-th pair found goes to row ``offset + m`` as (min, max) where that row is
    below ``limit`` (the others are only counted). Arrays as in ``_search_partners``; returns
    the number of pairs found.
    """
    count = 0
    for t in range(t0, t1):
        if key >= 0 and sorted_key[t] != key:
            continue
        rj = sorted_radius[t]
        if rj > ri:
            continue
        j = sorted_index[t]
        if rj == ri and j >= i:
            continue
        dx = cx - sorted_centre[t, 0]
        dy = cy - sorted_centre[t, 1]
        dz = cz - sorted_centre[t, 2]
        reach = ri + rj + skin
        if dx * dx + dy * dy + dz * dz < reach * reach:
            if offset + count < limit:
                pair_i[offset + count] = min(i, j)
                pair_j[offset + count] = max(i, j)
            count += 1
    return count


@jit(inline="always")
def _search_partners(s, offset, limit, skin, lo, inv_h, ncell, dense, mask, pad_rel, pad_abs,
                     cell_start, sorted_index, sorted_key, sorted_centre, sorted_radius,
                     pair_i, pair_j):
    """Count and write the candidates of the particle in sorted slot ``s``.

    Only partners of lower (radius, index) rank count, so each pair is found once. Pair ``m``
    found here goes to row ``offset + m`` of ``pair_i`` and ``pair_j`` as (smaller index,
    larger index), in a fixed cell-by-cell order, where that row is below ``limit``.

    Parameters
    ----------
    s, offset, limit : int
        Sorted slot of the searcher; the first row of its pairs; the end of the rows it may
        write.
    skin : float
        Verlet skin, m.
    lo, inv_h, ncell : (3,) float64, float, (3,) int64
        Grid origin (m), inverse cell edge (1/m) and cells per axis.
    dense, mask : bool, int
        Bucket table mode and hash mask (see ``_cell_bucket``).
    pad_rel, pad_abs : float
        Relative and absolute (m) widening of the search box, which covers the rounding of cell
        coordinates and of the distance test.
    cell_start : (B + 1,) int64
        Bucket ``b`` holds sorted slots ``cell_start[b]`` to ``cell_start[b + 1] - 1``.
    sorted_index, sorted_key, sorted_centre, sorted_radius : (N,) int64, (N,) int64,
            (N, 3) float64, (N,) float64
        Particle index, linear cell key, bounding-sphere centre (m) and radius (m) per slot.
    pair_i, pair_j : (C,) int64, written below ``limit``
        Candidate pairs.

    Returns
    -------
    int
        Number of candidates of this particle among lower-ranked partners (written or not).
    """
    i = sorted_index[s]
    ri = sorted_radius[s]
    cx = sorted_centre[s, 0]
    cy = sorted_centre[s, 1]
    cz = sorted_centre[s, 2]
    nx = ncell[0]
    ny = ncell[1]
    nz = ncell[2]
    reach = (2.0 * ri + skin) * (1.0 + pad_rel) + pad_abs
    x0 = _cell_coord(cx - reach, lo[0], inv_h, nx)
    x1 = _cell_coord(cx + reach, lo[0], inv_h, nx)
    y0 = _cell_coord(cy - reach, lo[1], inv_h, ny)
    y1 = _cell_coord(cy + reach, lo[1], inv_h, ny)
    z0 = _cell_coord(cz - reach, lo[2], inv_h, nz)
    z1 = _cell_coord(cz + reach, lo[2], inv_h, nz)
    count = 0
    for iz in range(z0, z1 + 1):
        for iy in range(y0, y1 + 1):
            row = nx * (iy + ny * iz)
            if dense:
                # A dense table stores a row of cells contiguously: one slot range, no key check.
                count += _scan_slots(cell_start[row + x0], cell_start[row + x1 + 1], -1, i, ri,
                                     cx, cy, cz, skin, offset + count, limit, sorted_index,
                                     sorted_key, sorted_centre, sorted_radius, pair_i, pair_j)
                continue
            for ix in range(x0, x1 + 1):
                b = _cell_bucket(ix, iy, iz, row + ix, False, mask)
                count += _scan_slots(cell_start[b], cell_start[b + 1], row + ix, i, ri, cx, cy,
                                     cz, skin, offset + count, limit, sorted_index, sorted_key,
                                     sorted_centre, sorted_radius, pair_i, pair_j)
    return count


# Slot chunks of the parallel searches: each chunk is one serial loop with the search inlined
# (kernels._jit: a call per particle passing these arrays cost more than the search itself).
SEARCH_CHUNKS = 64


@jit
def _search_range(s0, s1, first, base, limit, skin, lo, inv_h, ncell, dense, mask, pad_rel,
                  pad_abs, cell_start, sorted_index, sorted_key, sorted_centre, sorted_radius,
                  partner_offset, pair_i, pair_j):
    """``_search_partners`` for sorted slots s0 .. s1 - 1.

    ``first``: their counts go to ``partner_offset[s + 1]`` and their pairs, in slot order, to
    rows ``base`` on, as far as ``limit``; returns True when they did not all fit. Otherwise
    the pairs of slot s are written from row ``partner_offset[s]`` (the prefix sums of the
    counts) up to ``limit``; returns False."""
    if not first:
        for s in range(s0, s1):
            _search_partners(s, partner_offset[s], limit, skin, lo, inv_h, ncell, dense, mask,
                             pad_rel, pad_abs, cell_start, sorted_index, sorted_key,
                             sorted_centre, sorted_radius, pair_i, pair_j)
        return False
    row = base
    for s in range(s0, s1):
        count = _search_partners(s, row, limit, skin, lo, inv_h, ncell, dense, mask, pad_rel,
                                 pad_abs, cell_start, sorted_index, sorted_key, sorted_centre,
                                 sorted_radius, pair_i, pair_j)
        partner_offset[s + 1] = count
        row += count
    return row > limit


@jit
def _counting_sort_pairs(key_of, src_i, src_j, dst_i, dst_j, n_pairs, n, count):
    """Stable counting sort of pairs by ``src_i`` (``key_of == 0``) or by ``src_j`` (1).

    Rows ``0 .. n_pairs - 1`` of ``src_i``/``src_j`` ((C,) int64, indices in ``[0, n)``) go
    sorted to ``dst_i``/``dst_j`` ((C,) int64, written); ``count`` ((n + 1,) int64) is scratch.
    """
    for k in range(n + 1):
        count[k] = 0
    for p in range(n_pairs):
        k = src_i[p] if key_of == 0 else src_j[p]
        count[k + 1] += 1
    for k in range(n):
        count[k + 1] += count[k]
    for p in range(n_pairs):
        k = src_i[p] if key_of == 0 else src_j[p]
        q = count[k]
        count[k] = q + 1
        dst_i[q] = src_i[p]
        dst_j[q] = src_j[p]


@jit(parallel=True)
def broadphase_build(centre, radius, active, skin, cell_size, cell_start, sorted_index,
                     sorted_key, sorted_centre, sorted_radius, partner_offset, pair_i, pair_j,
                     spare_i, spare_j):
    """Candidate pairs of bounding spheres, sorted by (i, j), on a uniform cell grid.

    Finds every pair ``i < j`` of active particles with ``|c_i - c_j| < r_i + r_j + skin``.
    See the module docstring for the search and the ordering.

    Parameters
    ----------
    centre : (N, 3) float64
        Bounding-sphere centres (geometric origins), world frame, m. Active rows must be finite.
    radius : (N,) float64
        Bounding-sphere radii, m, >= 0.
    active : (N,) bool
        Particles that take part. Inactive ones (discharged) are ignored.
    skin : float
        Verlet skin, m, >= 0.
    cell_size : float
        Cell edge, m (``cell_size_for`` gives the default). Any positive value is correct, and
        the kernel enlarges it if the grid would exceed 2**20 cells on an axis. A value that is
        not positive falls back to ``2 max(r) + skin``.
    cell_start : (B + 1,) int64, written
        Bucket table, B >= 1. It is dense when the active bounding box has at most B cells and
        hashed otherwise. About 8 N is a good size.
    sorted_index, sorted_key : (N,) int64, written
        Scratch: particle index and cell key per slot, in bucket order.
    sorted_centre : (N, 3) float64, written
        Scratch: centres in bucket order, m.
    sorted_radius : (N,) float64, written
        Scratch: radii in bucket order, m.
    partner_offset : (N + 1,) int64, written
        Scratch: per-slot pair counts, then their prefix sums, then sort counters.
    pair_i, pair_j : (C,) int64, written
        Output: rows ``0 .. n_pairs - 1`` hold the pairs, ``pair_i < pair_j``, sorted by
        (pair_i, pair_j). Nothing is written when ``n_pairs > C``.
    spare_i, spare_j : (C,) int64, written
        Scratch for the search and the sort, with the same capacity as the output.

    Returns
    -------
    int
        ``n_pairs``, the number of candidate pairs. A value greater than
        ``C = min(len(pair_i), len(pair_j), len(spare_i), len(spare_j))`` means overflow. The
        output is then untouched, and the caller reallocates at least ``n_pairs`` rows and
        calls again.
    """
    n = centre.shape[0]
    if cell_start.shape[0] < 2:
        raise ValueError("cell_start needs at least 2 entries")
    capacity = min(min(pair_i.shape[0], pair_j.shape[0]), min(spare_i.shape[0], spare_j.shape[0]))

    lo = np.empty(3)
    hi = np.empty(3)
    for d in range(3):
        lo[d] = np.inf
        hi[d] = -np.inf
    n_active = 0
    r_max = 0.0
    abs_max = 0.0
    for k in range(n):
        if not active[k]:
            continue
        n_active += 1
        r_max = max(r_max, radius[k])
        for d in range(3):
            x = centre[k, d]
            lo[d] = min(lo[d], x)
            hi[d] = max(hi[d], x)
            abs_max = max(abs_max, abs(x))
    if n_active < 2:
        return 0

    h = cell_size
    if not h > 0.0:
        h = 2.0 * r_max + skin
    if not h > 0.0:
        # Zero radii and zero skin: no pair can qualify, any cell works.
        h = 1.0
    extent = max(hi[0] - lo[0], max(hi[1] - lo[1], hi[2] - lo[2]))
    h = max(h, extent / (MAX_CELLS_PER_AXIS - 1))
    inv_h = 1.0 / h
    ncell = np.empty(3, dtype=np.int64)
    for d in range(3):
        ncell[d] = int(math.floor((hi[d] - lo[d]) * inv_h)) + 1
    n_buckets_max = cell_start.shape[0] - 1
    total_cells = ncell[0] * ncell[1] * ncell[2]
    dense = total_cells <= n_buckets_max
    if dense:
        n_buckets = total_cells
        mask = 0
    else:
        n_buckets = 1
        while 2 * n_buckets <= n_buckets_max:
            n_buckets *= 2
        mask = n_buckets - 1

    # Counting sort of the active particles into buckets, in index order within a bucket.
    for b in range(n_buckets + 1):
        cell_start[b] = 0
    for k in range(n):
        if not active[k]:
            continue
        ix = _cell_coord(centre[k, 0], lo[0], inv_h, ncell[0])
        iy = _cell_coord(centre[k, 1], lo[1], inv_h, ncell[1])
        iz = _cell_coord(centre[k, 2], lo[2], inv_h, ncell[2])
        key = ix + ncell[0] * (iy + ncell[1] * iz)
        cell_start[_cell_bucket(ix, iy, iz, key, dense, mask)] += 1
    acc = 0
    for b in range(n_buckets):
        c = cell_start[b]
        cell_start[b] = acc
        acc += c
    for k in range(n):
        if not active[k]:
            continue
        ix = _cell_coord(centre[k, 0], lo[0], inv_h, ncell[0])
        iy = _cell_coord(centre[k, 1], lo[1], inv_h, ncell[1])
        iz = _cell_coord(centre[k, 2], lo[2], inv_h, ncell[2])
        key = ix + ncell[0] * (iy + ncell[1] * iz)
        b = _cell_bucket(ix, iy, iz, key, dense, mask)
        s = cell_start[b]
        cell_start[b] = s + 1
        sorted_index[s] = k
        sorted_key[s] = key
        sorted_radius[s] = radius[k]
        for d in range(3):
            sorted_centre[s, d] = centre[k, d]
    # The scatter advanced each start to the next bucket's start; shift back.
    for b in range(n_buckets, 0, -1):
        cell_start[b] = cell_start[b - 1]
    cell_start[0] = 0

    # Rounding of cell coordinates is at most a few ulps of the coordinates and of the grid index.
    pad_rel = 1e-9
    pad_abs = 1e-9 * h + 1e-12 * abs_max
    # One search: chunk c of the searchers writes its pairs, in slot order, to its own share
    # of the spare rows and counts them. Where every chunk's pairs fit its share, they are
    # copied to their rows of the output (the prefix sums of the counts); otherwise a second
    # search writes them there. Either way the rows are the same, on any thread count.
    chunks = min(n_active, SEARCH_CHUNKS)
    spilled = np.zeros(chunks, np.bool_)
    for c in numba.prange(chunks):
        spilled[c] = _search_range(c * n_active // chunks, (c + 1) * n_active // chunks, True,
                                   c * capacity // chunks, (c + 1) * capacity // chunks, skin,
                                   lo, inv_h, ncell, dense, mask, pad_rel, pad_abs, cell_start,
                                   sorted_index, sorted_key, sorted_centre, sorted_radius,
                                   partner_offset, spare_i, spare_j)
    partner_offset[0] = 0
    for s in range(n_active):
        partner_offset[s + 1] += partner_offset[s]
    n_pairs = partner_offset[n_active]
    if n_pairs > capacity:
        return n_pairs
    if spilled.any():
        for c in numba.prange(chunks):
            _search_range(c * n_active // chunks, (c + 1) * n_active // chunks, False, 0,
                          capacity, skin, lo, inv_h, ncell, dense, mask, pad_rel, pad_abs,
                          cell_start, sorted_index, sorted_key, sorted_centre, sorted_radius,
                          partner_offset, pair_i, pair_j)
    else:
        for c in numba.prange(chunks):
            base = c * capacity // chunks
            first = partner_offset[c * n_active // chunks]
            for m in range(partner_offset[(c + 1) * n_active // chunks] - first):
                pair_i[first + m] = spare_i[base + m]
                pair_j[first + m] = spare_j[base + m]
    # LSD order: stable by j, then stable by i, gives (i, j) lexicographic order.
    _counting_sort_pairs(1, pair_i, pair_j, spare_i, spare_j, n_pairs, n, partner_offset)
    _counting_sort_pairs(0, spare_i, spare_j, pair_i, pair_j, n_pairs, n, partner_offset)
    return n_pairs


@jit
def needs_rebuild(centre, centre_at_build, active, active_at_build, skin):
    """True when the Verlet list built at ``centre_at_build`` may have missed an overlap.

    That is the case when some active particle's bounding-sphere centre has moved more than
    ``skin / 2`` since the build (``|c - c_build| > skin / 2``), or when a particle is active now
    but was not at the build. Particles deactivated since the build never force a rebuild, and
    their stale pairs are masked by the caller. While this returns False, every pair of active
    particles whose bounding spheres overlap (``|c_i - c_j| < r_i + r_j``) is in the list, since
    each moved at most ``skin / 2``. The geometric origin of an off-centre body moves as it spins,
    so pass bounding-sphere centres, not mass centres. Radii are assumed unchanged.

    Parameters
    ----------
    centre : (N, 3) float64
        Bounding-sphere centres now, world frame, m.
    centre_at_build : (N, 3) float64
        Bounding-sphere centres passed to the last build, m.
    active : (N,) bool
        Active flags now.
    active_at_build : (N,) bool
        Active flags passed to the last build.
    skin : float
        Skin of the last build, m.

    Returns
    -------
    bool
        Whether to rebuild. A NaN displacement also returns True, so the build's input check
        reports it.
    """
    # One pass without a branch (no early return): the test runs before every force
    # evaluation and almost always finds nothing, and LLVM vectorises it so (the 6000-sphere
    # hopper's test 9.6 -> 3.9 us); flat views of the (N, 3) arrays give it constant strides.
    limit = 0.25 * skin * skin
    c = centre.reshape(-1)
    b = centre_at_build.reshape(-1)
    moved = False
    for k in range(active.shape[0]):
        dx = c[3 * k] - b[3 * k]
        dy = c[3 * k + 1] - b[3 * k + 1]
        dz = c[3 * k + 2] - b[3 * k + 2]
        far = not (dx * dx + dy * dy + dz * dz <= limit)
        moved |= active[k] & (far | (not active_at_build[k]))
    return moved


def cell_size_for(radius, active, skin):
    """Default cell edge: ``2 median(r) + skin`` over the active particles, m.

    Cells sized from the typical particle keep the small-particle searches to one layer of
    neighbours; larger particles search further (see the module docstring). Falls back to
    ``2 max(r) + skin`` when that is zero, and to 1 m when no particle is active.
    """
    r = np.asarray(radius, dtype=np.float64)[np.asarray(active, dtype=bool)]
    if r.size == 0:
        return 1.0
    h = 2.0 * float(np.median(r)) + skin
    if not h > 0.0:
        h = 2.0 * float(r.max()) + skin
    return h if h > 0.0 else 1.0


def build_pairs(centre, radius, active, skin, capacity_hint=None, cell_size=None, n_buckets=None):
    """Candidate pairs ``(pair_i, pair_j)`` of bounding spheres, growing the output until it fits.

    Plain-Python wrapper around ``broadphase_build``. It checks the input, allocates the
    workspace, and retries with a larger output on overflow.

    Parameters
    ----------
    centre : (N, 3) float64
        Bounding-sphere centres, m.
    radius : (N,) float64
        Bounding-sphere radii, m.
    active : (N,) bool
        Participating particles.
    skin : float
        Verlet skin, m.
    capacity_hint : int, optional
        Initial number of pair rows (default ``8 N + 16``).
    cell_size : float, optional
        Cell edge, m (default ``cell_size_for``).
    n_buckets : int, optional
        Bucket-table size B (default ``8 N + 64``). Smaller values force the hashed table.

    Returns
    -------
    pair_i, pair_j : (P,) int64
        Candidate pairs with ``pair_i < pair_j``, sorted by (pair_i, pair_j).
    """
    centre = np.ascontiguousarray(centre, dtype=np.float64)
    n = centre.shape[0] if centre.ndim == 2 else -1
    if centre.ndim != 2 or centre.shape[1] != 3:
        raise ValueError(f"centre must have shape (N, 3), got {centre.shape}")
    radius = np.ascontiguousarray(radius, dtype=np.float64)
    active = np.ascontiguousarray(active, dtype=np.bool_)
    if radius.shape != (n,) or active.shape != (n,):
        raise ValueError(f"radius and active must have shape ({n},), got {radius.shape} and "
                         f"{active.shape}")
    skin = float(skin)
    if not (math.isfinite(skin) and skin >= 0.0):
        raise ValueError(f"skin must be finite and >= 0, got {skin}")
    if not np.all(np.isfinite(centre[active])):
        raise ValueError("active particles have non-finite centres")
    r_active = radius[active]
    if not np.all(np.isfinite(r_active) & (r_active >= 0.0)):
        raise ValueError("active particles need finite radii >= 0")
    h = cell_size_for(radius, active, skin) if cell_size is None else float(cell_size)
    buckets = 8 * n + 64 if n_buckets is None else max(1, int(n_buckets))
    capacity = 8 * n + 16 if capacity_hint is None else max(0, int(capacity_hint))

    cell_start = np.empty(buckets + 1, dtype=np.int64)
    sorted_index = np.empty(n, dtype=np.int64)
    sorted_key = np.empty(n, dtype=np.int64)
    sorted_centre = np.empty((n, 3), dtype=np.float64)
    sorted_radius = np.empty(n, dtype=np.float64)
    partner_offset = np.empty(n + 1, dtype=np.int64)
    while True:
        pair_i = np.empty(capacity, dtype=np.int64)
        pair_j = np.empty(capacity, dtype=np.int64)
        spare_i = np.empty(capacity, dtype=np.int64)
        spare_j = np.empty(capacity, dtype=np.int64)
        n_pairs = broadphase_build(centre, radius, active, skin, h, cell_start, sorted_index,
                                   sorted_key, sorted_centre, sorted_radius, partner_offset,
                                   pair_i, pair_j, spare_i, spare_j)
        if n_pairs <= capacity:
            return pair_i[:n_pairs].copy(), pair_j[:n_pairs].copy()
        capacity = n_pairs + n_pairs // 8
