//! Binned SAH build (Wald, "On fast Construction of SAH-based Bounding Volume Hierarchies", 2007),
//! parallel over subtrees with `rayon::join` and over primitives for the binning of big nodes.
//!
//! Primitive references are partitioned in place, so a subtree owns a contiguous range of them
//! and subtrees build in parallel without locks. A subtree built on one thread writes its nodes
//! straight into its own vector in the final layout (depth-first, sibling pairs adjacent); one
//! pass at the end copies those vectors into the BVH's node array (`lay_out`).
//!
//! That replaced a sparse node array of `2n − 1` slots (64 MB at a million primitives, each
//! subtree owning a disjoint range of it) and a compaction walk over it: the same nodes in the
//! same order, bit for bit (a hash of every node compared on the dense field 1M and 100k,
//! million_spheres, sphere_cube, hundred_spheres and meshes), and a faster build: dense field
//! 1M, 2 threads, three alternating rounds of five builds, medians 153/145/138 → 143/119/128 ms;
//! million_spheres 140/140/141 → 113/102/115 ms. The sparse array's pages were faulted and
//! cleared (64 MB) and the compaction missed the cache about once per node.

use super::{Bvh, Node, NodePair};
use crate::geometry::aabb::Aabb;
use glam::Vec4;
use rayon::prelude::*;

/// Bins per axis. 16 was no better than 12 in SAH cost on the field scene; 8 cost 2% more rays.
const BINS: usize = 12;

/// Past this depth the builder stops using SAH and splits at the object median, so that the
/// depth stays below `FORCE_MEDIAN_DEPTH + log2(n) < STACK_SIZE` even on adversarial inputs (one
/// huge sphere among tiny ones makes SAH peel one primitive off per level).
pub const FORCE_MEDIAN_DEPTH: u32 = 32;

/// Subtrees with fewer primitives than this are built on the current thread.
const PARALLEL_SUBTREE: usize = 4096;
/// Nodes with more primitives than this bin in parallel.
const PARALLEL_BINNING: usize = 1 << 16;

/// The SAH cost model and leaf limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BuildParams {
    /// Cost of one node visit relative to one primitive test.
    pub traversal_cost: f32,
    /// Leaves never hold more than this (a hard cap; SAH usually stops earlier).
    pub max_leaf: usize,
}

impl Default for BuildParams {
    fn default() -> Self {
        // Tuned on million_spheres, 2 threads, packet path, by CPU time per frame (the machine
        // was shared): traversal cost 1 → 133 ms (81.7 B/sphere), 2 → 131 ms, 4 → 120–123 ms,
        // 8 with leaves of at most 8 → 114 ms (28.4 B/sphere), 8 or 16 with leaves of 16 →
        // 122–124 ms (24.3 B/sphere). An 8-wide sphere test costs about as much as a node visit
        // with its two box tests, so leaves of a few spheres pay.
        BuildParams {
            traversal_cost: 8.0,
            max_leaf: 8,
        }
    }
}

/// A primitive reference: its box, with the original index in the `w` lane of `min`.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(16))]
struct PrimRef {
    min: Vec4,
    max: Vec4,
}

impl PrimRef {
    #[inline]
    fn id(&self) -> u32 {
        self.min.w.to_bits()
    }
}

#[derive(Clone, Copy, Debug)]
struct Box4 {
    min: Vec4,
    max: Vec4,
}

impl Box4 {
    const EMPTY: Box4 = Box4 {
        min: Vec4::splat(f32::INFINITY),
        max: Vec4::splat(f32::NEG_INFINITY),
    };

    #[inline]
    fn grow(&mut self, p: &PrimRef) {
        self.min = self.min.min(p.min);
        self.max = self.max.max(p.max);
    }

    #[inline]
    fn union(self, o: Box4) -> Box4 {
        Box4 {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }

    #[inline]
    fn half_area(&self) -> f32 {
        let e = self.max - self.min;
        if e.x < 0.0 {
            return 0.0;
        }
        e.x * e.y + e.y * e.z + e.z * e.x
    }

    fn to_aabb(self) -> Aabb {
        Aabb {
            min: [self.min.x, self.min.y, self.min.z],
            max: [self.max.x, self.max.y, self.max.z],
        }
    }
}

/// Per-bin boxes and counts along the one axis being binned.
#[derive(Clone, Copy)]
struct Bins {
    boxes: [Box4; BINS],
    counts: [u32; BINS],
}

impl Bins {
    fn empty() -> Self {
        Bins {
            boxes: [Box4::EMPTY; BINS],
            counts: [0; BINS],
        }
    }

    #[inline]
    fn add(&mut self, bin: usize, p: &PrimRef) {
        self.boxes[bin].grow(p);
        self.counts[bin] += 1;
    }

    fn merge(mut self, o: Bins) -> Self {
        for b in 0..BINS {
            self.boxes[b] = self.boxes[b].union(o.boxes[b]);
            self.counts[b] += o.counts[b];
        }
        self
    }
}

/// Maps a primitive's doubled centroid to its bin along `axis`.
///
/// Only the node's longest axis is binned (Wald 2007 bins the largest centroid extent too).
/// Binning all three axes found a 1.5% cheaper SAH tree on million_spheres but made the build
/// 2.4× slower, and the frame time did not move.
#[derive(Clone, Copy)]
struct BinMap {
    axis: usize,
    origin2: f32,
    scale: f32,
}

impl BinMap {
    /// `None` when the node has no extent to bin along (coincident primitives).
    fn new(bounds: &Box4) -> Option<Self> {
        let e = bounds.max - bounds.min;
        let axis = if e.x >= e.y && e.x >= e.z {
            0
        } else if e.y >= e.z {
            1
        } else {
            2
        };
        let extent2 = 2.0 * e[axis];
        (extent2 > 0.0).then(|| BinMap {
            axis,
            origin2: 2.0 * bounds.min[axis],
            scale: BINS as f32 / extent2,
        })
    }

    /// The bin of `p` when `A` is `self.axis`. The axis is a type parameter so that the loops
    /// over primitives read a fixed lane of each box, not one chosen at run time for every
    /// primitive. Dense field 1M, 1 thread pinned, the fastest of
    /// eight builds in alternating rounds: the recursion 210–214 → 192–200 ms (a third round
    /// was disturbed).
    ///
    /// The scaled position is clamped to `[0, BINS − 1]` in float before it is truncated, which
    /// gives every finite or infinite `x` the bin `min(x as usize, BINS − 1)` gives it (`as`
    /// saturates negatives to 0) and NaN bin 0 as well (`f32::max` returns the other operand),
    /// so the tree is unchanged (the same 355,173 nodes and SAH cost on the dense field 1M); the
    /// truncation is then one instruction, without the range checks and branches of a
    /// saturating `as`. Measured against the saturating form, 2 threads, alternating rounds,
    /// medians of seven builds (2026-12-21): dense field 1M, the recursion 228.9 / 284.2 /
    /// 253.7 → 203.3 / 220.9 / 188.5 ms and, in a quieter hour, 183.7 / 203.3 / 212.4 →
    /// 161.3 / 167.9 / 155.4 ms, the whole BVH build 224.1 / 265.8 / 255.5 → 192.2 / 209.1 /
    /// 190.6 ms; million_spheres, the recursion 158.3 / 163.2 → 141.4 / 143.9 ms, the build
    /// 194.3 / 199.1 → 174.9 / 176.2 ms.
    #[inline]
    fn bin<const A: usize>(&self, p: &PrimRef) -> usize {
        let c2 = p.min[A] + p.max[A];
        let x = ((c2 - self.origin2) * self.scale)
            .max(0.0)
            .min((BINS - 1) as f32);
        // SAFETY: `x` is finite and within `[0, BINS − 1]`, so it fits in a `u32`.
        unsafe { x.to_int_unchecked::<u32>() as usize }
    }

    /// Whether `bin(p) < split` (for `1 ≤ split < BINS`), by one float comparison: with `x` the
    /// scaled position, `min(x as usize, BINS − 1) < split` ⇔ `x as usize < split` ⇔ `x < split`
    /// for `x ≥ 0`, and negative and NaN `x` (bin 0) satisfy `!(x >= split)` too. So the
    /// partition sends every primitive to the side its bin says, and the tree is unchanged
    /// (checked: the same nodes and leaf order, bit for bit, on the dense field).
    ///
    /// Why: the saturating `as usize` conversion is a compare, a convert and a fix-up per
    /// primitive in the partition loop, the build's hottest (43% of `build_rec`'s samples).
    /// Measured in the partition-and-bin recursion alone, dense field 1M, 2 threads, 3
    /// alternating rounds in each of two sessions (the machine shared with compiles and
    /// benchmarks): median 414 → 364 ms and 210 → 185 ms.
    #[inline]
    fn goes_left<const A: usize>(&self, p: &PrimRef, split: f32) -> bool {
        let c2 = p.min[A] + p.max[A];
        !((c2 - self.origin2) * self.scale >= split)
    }
}

/// Tried: four interleaved bin sets for every node (primitive `k` into set `k mod 4`, merged at
/// the end): recursion 364 → 368 ms and 185 → 185 ms (dense field 1M, 2 threads, 3 alternating
/// rounds, two sessions); not kept. Two sets, and only for nodes of `TWO_BIN_SETS` or more, did
/// pay later (at `TWO_BIN_SETS`): the sets' clearing and merging is a fixed cost per node, and
/// most nodes are small. Also tried: binning the children inside the parent's partition loop
/// (their bin maps follow from the split's boxes, so the bins are the same), saving a pass over
/// the primitives per level: 414 → 475 ms and 210 → 251 ms; not kept (the loop's extra work
/// cost more than the pass it saved).
fn bin_serial(prims: &[PrimRef], map: &BinMap) -> Bins {
    match map.axis {
        0 => bin_axis::<0>(prims, map),
        1 => bin_axis::<1>(prims, map),
        _ => bin_axis::<2>(prims, map),
    }
}

/// Nodes with at least this many primitives bin into two sets, even and odd primitives, merged
/// at the end: neighbouring primitives often fall in the same bin, and with one set each
/// update's load waits for the previous update's store to that bin. Dense field 1M, 1 thread
/// pinned, the fastest two of six builds in three alternating rounds: the recursion 145–177 →
/// 137–160 ms with two sets from 128 primitives up; from 2 up, the nodes below 4,096
/// primitives got slower (two sets to clear and merge) while the big ones got faster. The
/// merged boxes equal one set's but for the sign of zero bounds (`min(−0, +0)` depends on the
/// order; sphere boxes never hold −0). Also
/// tried: four sets from 1,024 primitives up, within the noise (2 threads, four alternating
/// rounds of six builds, medians 152/178/161/123 → 151/146/144/147 ms); not kept.
const TWO_BIN_SETS: usize = 128;

fn bin_axis<const A: usize>(prims: &[PrimRef], map: &BinMap) -> Bins {
    let mut even = Bins::empty();
    if prims.len() < TWO_BIN_SETS {
        for p in prims {
            even.add(map.bin::<A>(p), p);
        }
        return even;
    }
    let mut odd = Bins::empty();
    let pairs = prims.chunks_exact(2);
    if let [last] = pairs.remainder() {
        even.add(map.bin::<A>(last), last);
    }
    for pair in pairs {
        even.add(map.bin::<A>(&pair[0]), &pair[0]);
        odd.add(map.bin::<A>(&pair[1]), &pair[1]);
    }
    even.merge(odd)
}

fn bin_prims(prims: &[PrimRef], map: &BinMap) -> Bins {
    if prims.len() > PARALLEL_BINNING {
        prims
            .par_chunks(PARALLEL_BINNING / 4)
            .map(|c| bin_serial(c, map))
            .reduce(Bins::empty, Bins::merge)
    } else {
        bin_serial(prims, map)
    }
}

struct Split {
    /// Primitives in bins `< bin` go left.
    bin: usize,
    /// How many primitives go left.
    left_count: usize,
    cost: f32,
    left: Box4,
    right: Box4,
}

/// The cheapest split between bins (the first of equal costs), or `None` when every split leaves
/// a side empty.
///
/// Tried (2026-12-21): the best bin and its cost selected without a branch, the split's boxes
/// formed once at the end (the update of a whole `Split` on each improvement is a
/// data-dependent branch, and most of `choose_split`'s samples), tested to pick the same split:
/// not clearly faster, the BVH build 284.3 / 262.0 / 259.5 → 267.8 / 224.4 / 241.9 ms on the
/// dense field 1M but 189.6 / 202.8 / 211.4 → 209.0 / 258.4 / 226.6 ms on million_spheres (2
/// threads, three alternating rounds, medians of seven builds). Not kept.
fn best_split(bins: &Bins) -> Option<Split> {
    let mut best: Option<Split> = None;
    let mut right_area = [0.0f32; BINS];
    let mut right_count = [0u32; BINS];
    let mut right_box = [Box4::EMPTY; BINS];
    let (mut acc, mut n) = (Box4::EMPTY, 0u32);
    for b in (1..BINS).rev() {
        acc = acc.union(bins.boxes[b]);
        n += bins.counts[b];
        right_area[b] = acc.half_area();
        right_count[b] = n;
        right_box[b] = acc;
    }
    let (mut acc, mut n) = (Box4::EMPTY, 0u32);
    for b in 1..BINS {
        acc = acc.union(bins.boxes[b - 1]);
        n += bins.counts[b - 1];
        if n == 0 || right_count[b] == 0 {
            continue;
        }
        let cost = acc.half_area() * n as f32 + right_area[b] * right_count[b] as f32;
        if best.as_ref().is_none_or(|s| cost < s.cost) {
            best = Some(Split {
                bin: b,
                left_count: n as usize,
                cost,
                left: acc,
                right: right_box[b],
            });
        }
    }
    best
}

fn bounds_of(prims: &[PrimRef]) -> Box4 {
    if prims.len() > PARALLEL_BINNING {
        prims
            .par_chunks(PARALLEL_BINNING / 4)
            .map(bounds_of)
            .reduce(|| Box4::EMPTY, Box4::union)
    } else {
        let mut b = Box4::EMPTY;
        for p in prims {
            b.grow(p);
        }
        b
    }
}

/// In-place partition of `prims` whose first `nl` elements are to be those that satisfy
/// `left` (the binning has counted them): only the misplaced elements move, each swapped once
/// with one misplaced on the other side. Both parts are scanned in blocks of `BLOCK`, each
/// block's misplaced offsets gathered without a branch (Edelkamp & Weiß's BlockQuicksort
/// scheme, 2016), then swapped pairwise.
///
/// Why: the branch-free Lomuto loop it replaced (every element swapped with the boundary's,
/// the boundary advanced by the predicate) stored every element twice and was 30% of the
/// build's samples; the branchy two-pointer (Hoare) loop before it mispredicted on about half
/// the primitives. The order within each side differs from Lomuto's, so the leaf order and the
/// primitive ids do; the tree's nodes do not (the bins are order-independent). Measured: see
/// `BLOCK`.
///
/// Tried with Lomuto: a stable out-of-place partition into a second buffer (one read and one
/// write per primitive, the target index selected branch-free, the left count known from the
/// bins; the children then partition back, ping-pong, and the leaves write the order): the
/// same tree (355,173 nodes, SAH cost 9.03), but the BVH build took 228/214/189 → 263/271/236
/// ms (dense field 1M, 2 threads, three alternating rounds of five builds). The second 32 MB
/// buffer costs its page faults, and its writes miss where the in-place swap's lines are in
/// cache. And (2026-12-21) Lomuto's swaps with the boundary's element held in registers (the
/// loop swapped through the stack, and reloaded the slot it had just stored when the boundary
/// stayed): no faster, the recursion 170.5 / 171.2 / 160.7 → 168.7 / 172.6 / 186.1 ms on the
/// dense field 1M, 146.5 / 145.7 / 138.4 → 155.1 / 148.1 / 145.9 ms on million_spheres (2
/// threads, three alternating rounds, medians of seven builds).
fn partition(prims: &mut [PrimRef], nl: usize, left: impl Fn(&PrimRef) -> bool) {
    let n = prims.len();
    debug_assert!(nl <= n);
    // Per side: the misplaced offsets of its current block, the next one to swap, how many
    // there are, the block's start, and the next element not yet scanned.
    let (mut l_off, mut r_off) = ([0u8; BLOCK], [0u8; BLOCK]);
    let (mut l_at, mut l_len, mut l_base, mut l_next) = (0usize, 0usize, 0usize, 0usize);
    let (mut r_at, mut r_len, mut r_base, mut r_next) = (0usize, 0usize, nl, nl);
    loop {
        if l_at == l_len {
            if l_next >= nl {
                break;
            }
            let end = (l_next + BLOCK).min(nl);
            (l_at, l_base) = (0, l_next);
            l_len = misplaced(&prims[l_next..end], true, &left, &mut l_off);
            l_next = end;
            continue;
        }
        if r_at == r_len {
            if r_next >= n {
                break;
            }
            let end = (r_next + BLOCK).min(n);
            (r_at, r_base) = (0, r_next);
            r_len = misplaced(&prims[r_next..end], false, &left, &mut r_off);
            r_next = end;
            continue;
        }
        let m = (l_len - l_at).min(r_len - r_at);
        for t in 0..m {
            let (a, b) = (
                l_base + l_off[l_at + t] as usize,
                r_base + r_off[r_at + t] as usize,
            );
            prims.swap(a, b);
        }
        l_at += m;
        r_at += m;
    }
    debug_assert!(prims[..nl].iter().all(&left) && !prims[nl..].iter().any(&left));
}

/// For one block of `partition`'s scans (at most `BLOCK` elements) on the left side
/// (`left_side`) or the right: writes to `off` the offsets of the elements that belong on the
/// other side, without a branch, and returns how many there are.
#[inline(always)]
fn misplaced(
    block: &[PrimRef],
    left_side: bool,
    left: &impl Fn(&PrimRef) -> bool,
    off: &mut [u8; BLOCK],
) -> usize {
    let mut len = 0;
    for (k, p) in block.iter().enumerate() {
        off[len] = k as u8;
        len += (left(p) != left_side) as usize;
    }
    len
}

/// Elements per block of `partition`'s scans (offsets fit a byte).
///
/// Measured against the Lomuto loop, 2 threads, six alternating rounds, medians of seven
/// builds (2026-12-21): dense field 1M 192.8 / 190.3 / 205.9 / 195.0 / 192.5 / 197.4 → 173.5 /
/// 187.1 / 203.8 / 182.8 / 142.0 / 201.4 ms (median of the rounds 194 → 185), million_spheres
/// 167.7 / 164.7 / 182.2 / 170.7 / 161.7 / 171.2 → 168.6 / 157.5 / 133.4 / 158.1 / 125.1 /
/// 170.9 ms (169 → 158). Faster in ten rounds of twelve, by less than the machine's noise in
/// most; the same nodes and SAH cost, and the renders of the dense field 1M and 100k,
/// million_spheres and sphere_cube byte-identical (no exact tie between spheres changed its
/// winner with the ids).
const BLOCK: usize = 64;

struct Ctx {
    params: BuildParams,
    /// Make the leaves that no split can beat without binning them (always, but for the test
    /// that checks that this changes no node).
    early_leaves: bool,
}

/// What the recursion reports about a subtree it built.
#[derive(Clone, Copy)]
struct Subtree {
    /// Levels from its root to its deepest leaf.
    depth: u32,
    /// Its nodes, its root included.
    nodes: usize,
}

/// A subtree as the recursion returns it, to be laid out once at the end (`lay_out`).
enum Built {
    /// Built on one thread, in the BVH's own layout: pair 0 holds its root and an unused slot,
    /// and its descendants follow as sibling pairs in depth-first order, numbered from node 2.
    Serial(Vec<NodePair>),
    /// A node whose two subtrees were built in parallel (its `left_first` is set when laid out).
    Parallel(Node, Box<(Built, Built)>),
}

/// Decides how the node over `prims` splits, and partitions `prims` for it: `Some((nl, left
/// box, right box))` with the first `nl` primitives going left, or `None` for a leaf.
fn choose_split(
    ctx: &Ctx,
    prims: &mut [PrimRef],
    bounds: Box4,
    depth: u32,
) -> Option<(usize, Box4, Box4)> {
    let n = prims.len();
    // A split costs at least `traversal_cost` (its children's share is never negative), so a
    // node that may be a leaf and costs no more than that as one is a leaf whatever its bins
    // say: binning it would decide the same (for finite costs; where the boxes' areas overflow
    // to infinity the binned cost is NaN, and binning would split, into a valid tree too). Most leaves are made here (dense field 1M: the
    // same 355,173 nodes, bit for bit), and binning them was a third of the recursion's time:
    // 1 thread, 345 → 215 ms.
    let leaf_whatever_the_bins =
        ctx.early_leaves && n <= ctx.params.max_leaf && n as f32 <= ctx.params.traversal_cost;
    if n <= 1 || leaf_whatever_the_bins {
        return None;
    }
    let may_be_leaf = n <= ctx.params.max_leaf;
    if depth < FORCE_MEDIAN_DEPTH {
        let map = BinMap::new(&bounds);
        let split = map.and_then(|m| best_split(&bin_prims(prims, &m)).map(|s| (m, s)));
        if let Some((map, s)) = split {
            let leaf_cost = n as f32;
            let split_cost = ctx.params.traversal_cost + s.cost / bounds.half_area().max(1e-30);
            if split_cost >= leaf_cost && may_be_leaf {
                return None;
            }
            let split = s.bin as f32;
            let nl = s.left_count;
            match map.axis {
                0 => partition(prims, nl, |p| map.goes_left::<0>(p, split)),
                1 => partition(prims, nl, |p| map.goes_left::<1>(p, split)),
                _ => partition(prims, nl, |p| map.goes_left::<2>(p, split)),
            }
            debug_assert!(nl > 0 && nl < n);
            return Some((nl, s.left, s.right));
        }
    }
    if may_be_leaf {
        return None;
    }
    // Object median along the longest axis: all centroids share one bin (coincident
    // primitives), or the depth limit was reached.
    let e = bounds.max - bounds.min;
    let axis = if e.x >= e.y && e.x >= e.z {
        0
    } else if e.y >= e.z {
        1
    } else {
        2
    };
    let key = |p: &PrimRef| (p.min + p.max)[axis];
    let mid = n / 2;
    prims.select_nth_unstable_by(mid, |a, b| key(a).total_cmp(&key(b)));
    Some((mid, bounds_of(&prims[..mid]), bounds_of(&prims[mid..])))
}

/// A node with `bounds`: a leaf over `count` primitives from `first`, or (count 0) an interior
/// node whose children start at `first`.
fn node(bounds: &Box4, first: u32, count: u32) -> Node {
    let aabb = bounds.to_aabb();
    Node {
        min: aabb.min,
        left_first: first,
        max: aabb.max,
        count,
    }
}

/// Builds the subtree of `prims` (which start at primitive index `first`): in parallel above
/// `PARALLEL_SUBTREE` primitives, on this thread below.
fn build_rec(
    ctx: &Ctx,
    prims: &mut [PrimRef],
    first: u32,
    bounds: Box4,
    depth: u32,
) -> (Built, Subtree) {
    let n = prims.len();
    if n <= PARALLEL_SUBTREE {
        // Room for the usual node count (leaves of about three primitives); the vector grows
        // past it where leaves are smaller.
        let mut pairs = Vec::with_capacity(n / 3 + 2);
        pairs.push(NodePair([Node::EMPTY; 2]));
        let tree = build_serial(ctx, prims, first, bounds, depth, &mut pairs, 0);
        // No growth room kept: it would be held beside the node array while `lay_out` copies
        // (the memory budget counts the nodes twice, not more).
        pairs.shrink_to_fit();
        return (Built::Serial(pairs), tree);
    }
    let Some((nl, lb, rb)) = choose_split(ctx, prims, bounds, depth) else {
        let leaf = node(&bounds, first, n as u32);
        return (
            Built::Serial(vec![NodePair([leaf, Node::EMPTY])]),
            Subtree { depth: 1, nodes: 1 },
        );
    };
    let (left_prims, right_prims) = prims.split_at_mut(nl);
    let ((left, dl), (right, dr)) = rayon::join(
        || build_rec(ctx, left_prims, first, lb, depth + 1),
        || build_rec(ctx, right_prims, first + nl as u32, rb, depth + 1),
    );
    let tree = Subtree {
        depth: 1 + dl.depth.max(dr.depth),
        nodes: 1 + dl.nodes + dr.nodes,
    };
    (
        Built::Parallel(node(&bounds, 0, 0), Box::new((left, right))),
        tree,
    )
}

/// Builds the subtree of `prims` into node `slot` of `pairs`, appending its descendants' pairs
/// in depth-first order (each node's children pair when the node is split, then the left
/// subtree, then the right): the layout the BVH keeps, so it is never compacted or copied but
/// once, by `lay_out`.
fn build_serial(
    ctx: &Ctx,
    prims: &mut [PrimRef],
    first: u32,
    bounds: Box4,
    depth: u32,
    pairs: &mut Vec<NodePair>,
    slot: usize,
) -> Subtree {
    let n = prims.len();
    let Some((nl, lb, rb)) = choose_split(ctx, prims, bounds, depth) else {
        pairs[slot / 2].0[slot % 2] = node(&bounds, first, n as u32);
        return Subtree { depth: 1, nodes: 1 };
    };
    let children = 2 * pairs.len();
    pairs.push(NodePair([Node::EMPTY; 2]));
    pairs[slot / 2].0[slot % 2] = node(&bounds, children as u32, 0);
    let (left_prims, right_prims) = prims.split_at_mut(nl);
    let dl = build_serial(ctx, left_prims, first, lb, depth + 1, pairs, children);
    let dr = build_serial(
        ctx,
        right_prims,
        first + nl as u32,
        rb,
        depth + 1,
        pairs,
        children + 1,
    );
    Subtree {
        depth: 1 + dl.depth.max(dr.depth),
        nodes: 1 + dl.nodes + dr.nodes,
    }
}

/// Lays `built` out with its root in node `slot` of `out` and its descendants appended in
/// depth-first order, as `build_serial` would have laid out the whole tree: each serial
/// subtree's pairs are copied once, their child indices moved by where they land.
fn lay_out(built: Built, out: &mut Vec<NodePair>, slot: usize) {
    match built {
        Built::Parallel(mut node, children) => {
            let l = 2 * out.len();
            out.push(NodePair([Node::EMPTY; 2]));
            node.left_first = l as u32;
            out[slot / 2].0[slot % 2] = node;
            let (left, right) = *children;
            lay_out(left, out, l);
            lay_out(right, out, l + 1);
        }
        Built::Serial(pairs) => {
            // Local node 2 (the first descendant) lands at node `base`.
            let base = 2 * out.len();
            let moved = |mut n: Node| {
                if !n.is_leaf() {
                    n.left_first = n.left_first - 2 + base as u32;
                }
                n
            };
            out[slot / 2].0[slot % 2] = moved(pairs[0].0[0]);
            out.extend(
                pairs[1..]
                    .iter()
                    .map(|p| NodePair([moved(p.0[0]), moved(p.0[1])])),
            );
        }
    }
}

/// Builds a BVH over primitives with the given boxes. Returns the BVH and the permutation into
/// leaf order: new primitive `k` is old primitive `order[k]`; the caller permutes its arrays.
pub fn build(prim_bounds: &[Aabb], params: BuildParams) -> (Bvh, Vec<u32>) {
    build_with(
        prim_bounds.len(),
        |i| prim_bounds[i],
        params,
        <[u32]>::to_vec,
    )
}

/// `build` over `n` primitives whose boxes `bounds(i)` computes, so that a caller with SoA
/// geometry need not materialize a box array (24 bytes per primitive, written and read once).
/// The permutation into leaf order goes to `permute`, whose result is returned beside the BVH:
/// it runs beside the build's last, serial phase (the nodes' layout), so the caller's
/// reordering of its arrays (9–20 ms at 1M) overlaps it. Measured, when that phase was a
/// compaction walk of 12–20 ms, against the permutation after the build (2 threads, three
/// alternating rounds of five builds, two runs): dense field 1M medians 176/128/130 →
/// 148/123/115 ms and 146/132/126 → 136/130/123 ms; million_spheres 106/138/100 → 97/109/151
/// ms (the last round disturbed) and 132/99/89 → 117/104/94 ms. A small gain on the dense
/// field, within the noise on million_spheres.
pub fn build_with<T: Send>(
    n: usize,
    bounds: impl Fn(usize) -> Aabb + Sync,
    params: BuildParams,
    permute: impl FnOnce(&[u32]) -> T + Send,
) -> (Bvh, T) {
    let ctx = Ctx {
        params,
        early_leaves: true,
    };
    build_in(n, bounds, &ctx, permute)
}

fn build_in<T: Send>(
    n: usize,
    bounds: impl Fn(usize) -> Aabb + Sync,
    ctx: &Ctx,
    permute: impl FnOnce(&[u32]) -> T + Send,
) -> (Bvh, T) {
    if n == 0 {
        return (Bvh::default(), permute(&[]));
    }
    // Huge pages for the references (and, with the sparse node array the build had then, for
    // that array): the build's page faults (one per 4 KB on first touch, each clearing its
    // page) were about a tenth of its time. Dense field 1M, 2 threads, three alternating rounds
    // of five builds: median 192/191/178 → 158/164/173 ms.
    let mut prims: Vec<PrimRef> = crate::huge::collect(n, |i| {
        let b = bounds(i);
        PrimRef {
            min: Vec4::new(b.min[0], b.min[1], b.min[2], f32::from_bits(i as u32)),
            max: Vec4::new(b.max[0], b.max[1], b.max[2], 0.0),
        }
    });
    // `w` carries the id bits; keep it out of the box arithmetic.
    let root_bounds = {
        let mut b = bounds_of(&prims);
        b.min.w = 0.0;
        b.max.w = 0.0;
        b
    };
    let (built, tree) = build_rec(ctx, &mut prims, 0, root_bounds, 1);
    let order: Vec<u32> = prims.par_iter().map(PrimRef::id).collect();
    drop(prims);

    // The nodes: root at 0, a padding slot at 1, then sibling pairs at even indices in
    // depth-first order (so each pair is one cache line). Allocated to the exact count, and
    // advised huge where the allocator hands out fresh memory (a reused block keeps its pages):
    // the traversal's node reads are scattered over it.
    let lay_out_all = || {
        let mut pairs: Vec<NodePair> = Vec::with_capacity(tree.nodes.div_ceil(2));
        crate::huge::advise(
            pairs.as_mut_ptr().cast::<u8>(),
            pairs.capacity() * size_of::<NodePair>(),
        );
        pairs.push(NodePair([Node::EMPTY; 2]));
        lay_out(built, &mut pairs, 0);
        debug_assert_eq!(pairs.len(), tree.nodes.div_ceil(2));
        pairs
    };
    let (pairs, permuted) = rayon::join(lay_out_all, || permute(&order));
    (Bvh::from_pairs(pairs, tree.depth, n), permuted)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Boxes of spheres with radii spanning 0.01–1 in a 40³ cube, from a fixed seed.
    fn random_sphere_boxes(n: usize) -> Vec<Aabb> {
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        (0..n)
            .map(|_| {
                let c = [40.0 * next(), 40.0 * next(), 40.0 * next()];
                Aabb::of_sphere(c, 0.01 + 0.99 * next() * next())
            })
            .collect()
    }

    /// The early-leaf rule claims to change no node: the tree built with it must equal, node for
    /// node and in its leaf order, the tree built by binning every node, for cost models where
    /// the rule applies to every leaf-sized node (traversal cost ≥ leaf cap), to some (below)
    /// and to none (traversal cost below 2).
    #[test]
    fn early_leaves_change_no_node() {
        let boxes = random_sphere_boxes(20_000);
        for (traversal_cost, max_leaf) in [(8.0, 8), (4.0, 8), (1.0, 4), (16.0, 16), (1.5, 2)] {
            let params = BuildParams {
                traversal_cost,
                max_leaf,
            };
            let build = |early_leaves| {
                let ctx = Ctx {
                    params,
                    early_leaves,
                };
                build_in(boxes.len(), |i| boxes[i], &ctx, <[u32]>::to_vec)
            };
            let (fast, fast_order) = build(true);
            let (binned, binned_order) = build(false);
            assert_eq!(fast.depth, binned.depth, "{params:?}");
            assert_eq!(fast.nodes(), binned.nodes(), "{params:?}");
            assert_eq!(fast_order, binned_order, "{params:?}");
            fast.validate(
                &fast_order
                    .iter()
                    .map(|&i| boxes[i as usize])
                    .collect::<Vec<_>>(),
            )
            .unwrap_or_else(|e| panic!("{params:?}: {e}"));
        }
    }

    /// `BinMap::bin` clamps in float and truncates without range checks; it must give every
    /// centroid the bin the saturating conversion `min(x as usize, BINS − 1)` gives, or the
    /// tree would change, and `goes_left` must send it to the side its bin says, or the
    /// partition (which moves primitives by the bins' count) would misplace it: checked on
    /// every bin edge and its float neighbours, far outside the node on both sides, the
    /// infinities and NaN (a degenerate box), and a sweep across it.
    #[test]
    fn float_clamped_bin_matches_the_saturating_conversion() {
        let map = BinMap {
            axis: 0,
            origin2: -3.0,
            scale: 0.75,
        };
        let saturating = |c2: f32| (((c2 - map.origin2) * map.scale) as usize).min(BINS - 1);
        let prim = |c2: f32| PrimRef {
            min: Vec4::new(c2, 0.0, 0.0, 0.0),
            max: Vec4::new(0.0, 0.0, 0.0, 0.0),
        };
        let mut centroids = vec![
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::MAX,
            f32::MIN,
            0.0,
            -0.0,
            -3.0,
            1e30,
            -1e30,
        ];
        for edge in 0..=BINS + 2 {
            let c2 = edge as f32 / map.scale + map.origin2;
            centroids.extend([c2.next_down(), c2, c2.next_up()]);
        }
        centroids.extend((-4000..4000).map(|k| k as f32 * 0.01));
        for c2 in centroids {
            let bin = map.bin::<0>(&prim(c2));
            assert_eq!(bin, saturating(c2), "centroid {c2}");
            // The partition trusts the bins' left count, so each split's one-compare side test
            // must agree with the bin.
            for split in 1..BINS {
                assert_eq!(
                    map.goes_left::<0>(&prim(c2), split as f32),
                    bin < split,
                    "centroid {c2}, split {split}"
                );
            }
        }
    }

    /// `partition` moves only misplaced elements and trusts the count it is given: with that
    /// count right, the first `nl` elements must be exactly those that go left, the rest those
    /// that go right, and nothing lost or duplicated. Checked on random, all-left, all-right,
    /// alternating and block-edge patterns, for every length up to 200 and at 10,000.
    #[test]
    fn partition_puts_every_element_on_its_side() {
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for n in (0..=200).chain([10_000]) {
            for rule in 0..5 {
                let key = |i: usize, r: u64| match rule {
                    0 => (r % 2) as f32,
                    1 => 0.0,
                    2 => 1.0,
                    3 => (i % 2) as f32,
                    // Runs of 64 and 65: misplaced elements at block edges on both sides.
                    _ => ((i / (64 + i % 2)) % 2) as f32,
                };
                let mut prims: Vec<PrimRef> = (0..n)
                    .map(|i| PrimRef {
                        min: Vec4::new(key(i, next()), 0.0, 0.0, f32::from_bits(i as u32)),
                        max: Vec4::ZERO,
                    })
                    .collect();
                let left = |p: &PrimRef| p.min.x < 0.5;
                let nl = prims.iter().filter(|p| left(p)).count();
                partition(&mut prims, nl, left);
                assert!(
                    prims[..nl].iter().all(left),
                    "n {n}, rule {rule}: left part"
                );
                assert!(
                    !prims[nl..].iter().any(left),
                    "n {n}, rule {rule}: right part"
                );
                let mut ids: Vec<u32> = prims.iter().map(PrimRef::id).collect();
                ids.sort_unstable();
                assert!(
                    ids.iter().enumerate().all(|(i, &id)| id == i as u32),
                    "n {n}, rule {rule}: ids"
                );
            }
        }
    }
}
