//! BVH traversal: ordered single-ray (`closest1`/`occluded1`, generic over precision) and 8-wide
//! packet (`closest8`/`occluded8`) walks. Leaves are handed to a callback with their primitive
//! range, so the walk knows nothing about the primitive kind.
//!
//! Both walks visit the nearer child first and keep the farther one on a stack with its entry
//! distance, which is re-checked against the (possibly shrunk) `t` when it is popped. Every
//! cull by distance, in the box tests and at the pop, allows the kernels' error through
//! `aabb::reach`.

use super::{Bvh, STACK_SIZE, WalkStack};
use crate::geometry::aabb::{SlabRay1, SlabRay8, reach, reach8, slab1, slab8};
use crate::geometry::{Hit1, Hit8};
use crate::real::Real;
use crate::simd::{self, F8, Mask8};

/// Counters a walk adds to.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WalkStats {
    /// Nodes whose children's boxes were tested, plus leaves opened.
    pub nodes: u64,
    /// Leaves whose primitives were tested.
    pub leaves: u64,
    /// Grid cells visited by packet walks of the sphere grid (`grid`), one per packet step.
    pub cells: u64,
}

impl Bvh {
    /// Closest-hit walk of one ray. `leaf(first, count, hit)` tests the leaf's primitives and
    /// records a closer hit; `hit.t` starts at the ray's `tmax`.
    #[inline]
    pub fn closest1<R: Real>(
        &self,
        origin: R::V,
        dir: R::V,
        hit: &mut Hit1<R>,
        stats: &mut WalkStats,
        mut leaf: impl FnMut(usize, usize, &mut Hit1<R>),
    ) {
        let nodes = self.nodes();
        if nodes.is_empty() {
            return;
        }
        let ray = SlabRay1::<R>::new(origin, dir);
        if slab1(&ray, &nodes[0].bounds(), hit.t).is_none() {
            return;
        }
        let mut stack = WalkStack::<(u32, R), STACK_SIZE>::new((0, R::ZERO));
        let mut sp = 0usize;
        let mut node = &nodes[0];
        loop {
            stats.nodes += 1;
            if node.is_leaf() {
                stats.leaves += 1;
                leaf(node.left_first as usize, node.count as usize, hit);
            } else {
                let l = node.left_first as usize;
                let hl = slab1(&ray, &nodes[l].bounds(), hit.t);
                let hr = slab1(&ray, &nodes[l + 1].bounds(), hit.t);
                match (hl, hr) {
                    (Some(tl), Some(tr)) => {
                        let (near, far, tfar) = if tl <= tr {
                            (l, l + 1, tr)
                        } else {
                            (l + 1, l, tl)
                        };
                        stack.set(sp, (far as u32, tfar));
                        sp += 1;
                        node = &nodes[near];
                        continue;
                    }
                    (Some(_), None) => {
                        node = &nodes[l];
                        continue;
                    }
                    (None, Some(_)) => {
                        node = &nodes[l + 1];
                        continue;
                    }
                    (None, None) => {}
                }
            }
            // Pop the nearest pending node that can still hold a closer hit.
            loop {
                if sp == 0 {
                    return;
                }
                sp -= 1;
                let (i, tnear) = stack.get(sp);
                // `<=`: a primitive at exactly `hit.t` can still win by the tie rule; `reach`:
                // one a little past the box's entry can still be nearer (`aabb::CULL_SLACK`).
                if tnear <= reach(hit.t) {
                    node = &nodes[i as usize];
                    break;
                }
            }
        }
    }

    /// Any-hit walk of one ray over `(0, tmax)`; `leaf(first, count)` returns true when one of
    /// the leaf's primitives blocks the ray, which ends the walk.
    #[inline]
    pub fn occluded1<R: Real>(
        &self,
        origin: R::V,
        dir: R::V,
        tmax: R,
        stats: &mut WalkStats,
        mut leaf: impl FnMut(usize, usize) -> bool,
    ) -> bool {
        let nodes = self.nodes();
        if nodes.is_empty() {
            return false;
        }
        let ray = SlabRay1::<R>::new(origin, dir);
        let mut stack = WalkStack::<u32, STACK_SIZE>::new(0);
        let mut sp = 0usize;
        if slab1(&ray, &nodes[0].bounds(), tmax).is_some() {
            sp = 1;
        }
        while sp > 0 {
            sp -= 1;
            let node = &nodes[stack.get(sp) as usize];
            stats.nodes += 1;
            if node.is_leaf() {
                stats.leaves += 1;
                if leaf(node.left_first as usize, node.count as usize) {
                    return true;
                }
            } else {
                let l = node.left_first as usize;
                // Any-hit needs no order; the right child is pushed first only so the left is
                // taken first.
                if slab1(&ray, &nodes[l + 1].bounds(), tmax).is_some() {
                    stack.set(sp, (l + 1) as u32);
                    sp += 1;
                }
                if slab1(&ray, &nodes[l].bounds(), tmax).is_some() {
                    stack.set(sp, l as u32);
                    sp += 1;
                }
            }
        }
        false
    }

    /// Closest-hit walk of a packet. `hit.t` holds each lane's current closest distance (its `tmax`
    /// at the start) and only lanes in `active` take part; `leaf(first, count, hit)` tests the
    /// leaf's primitives against the packet and records closer hits.
    #[inline]
    pub fn closest8(
        &self,
        ray: &SlabRay8,
        active: Mask8,
        hit: &mut Hit8,
        stats: &mut WalkStats,
        mut leaf: impl FnMut(usize, usize, &mut Hit8),
    ) {
        let nodes = self.nodes();
        if nodes.is_empty() {
            return;
        }
        let inf = simd::splat(f32::INFINITY);
        // The far child's entry distance for lanes that do not enter it: NaN fails every
        // comparison, so those lanes never reopen it (with `<=` below, `inf` would for lanes
        // that have no hit yet).
        let never = simd::splat(f32::NAN);
        let (_, root_hit) = slab8(ray, &nodes[0].bounds(), hit.t);
        if simd::none(simd::and(root_hit, active)) {
            return;
        }
        let mut stack = WalkStack::<(u32, F8), STACK_SIZE>::new((0, inf));
        let mut sp = 0usize;
        let mut node = &nodes[0];
        loop {
            stats.nodes += 1;
            if node.is_leaf() {
                stats.leaves += 1;
                leaf(node.left_first as usize, node.count as usize, hit);
            } else {
                let l = node.left_first as usize;
                let (tl, ml) = slab8(ray, &nodes[l].bounds(), hit.t);
                let (tr, mr) = slab8(ray, &nodes[l + 1].bounds(), hit.t);
                let ml = simd::and(ml, active);
                let mr = simd::and(mr, active);
                let bl = simd::mask_bits(ml);
                let br = simd::mask_bits(mr);
                if bl != 0 && br != 0 {
                    // Front to back for the packet: the child that more of the lanes hitting both
                    // enter first goes first.
                    let both = simd::and(ml, mr);
                    let left_nearer =
                        simd::mask_bits(simd::and(both, simd::le(tl, tr))).count_ones();
                    let right_nearer = simd::mask_bits(both).count_ones() - left_nearer;
                    let (near, far, tfar) = if left_nearer >= right_nearer {
                        (l, l + 1, simd::select(mr, tr, never))
                    } else {
                        (l + 1, l, simd::select(ml, tl, never))
                    };
                    stack.set(sp, (far as u32, tfar));
                    sp += 1;
                    node = &nodes[near];
                    continue;
                } else if bl != 0 {
                    node = &nodes[l];
                    continue;
                } else if br != 0 {
                    node = &nodes[l + 1];
                    continue;
                }
            }
            // Early-out: skip a pending node no active lane can reach before its current t.
            loop {
                if sp == 0 {
                    return;
                }
                sp -= 1;
                let (i, tnear) = stack.get(sp);
                if simd::any(simd::and(active, simd::le(tnear, reach8(hit.t)))) {
                    node = &nodes[i as usize];
                    break;
                }
            }
        }
    }

    /// Any-hit walk of a packet over each lane's `(0, tmax)`. `blocked` gathers the lanes found
    /// blocked; `leaf(first, count, unblocked)` returns the lanes it blocks. The walk ends as
    /// soon as every active lane is blocked.
    #[inline]
    pub fn occluded8(
        &self,
        ray: &SlabRay8,
        active: Mask8,
        tmax: F8,
        stats: &mut WalkStats,
        mut leaf: impl FnMut(usize, usize, Mask8) -> Mask8,
    ) -> Mask8 {
        let nodes = self.nodes();
        let mut blocked = simd::mask_none();
        if nodes.is_empty() {
            return blocked;
        }
        let mut open = active;
        let mut stack = WalkStack::<u32, STACK_SIZE>::new(0);
        let mut sp = 0usize;
        let (_, root_hit) = slab8(ray, &nodes[0].bounds(), tmax);
        if simd::any(simd::and(root_hit, open)) {
            sp = 1;
        }
        while sp > 0 {
            sp -= 1;
            let node = &nodes[stack.get(sp) as usize];
            stats.nodes += 1;
            if node.is_leaf() {
                stats.leaves += 1;
                blocked = simd::or(
                    blocked,
                    leaf(node.left_first as usize, node.count as usize, open),
                );
                open = simd::and_not(active, blocked);
                if simd::none(open) {
                    break;
                }
            } else {
                let l = node.left_first as usize;
                // Left first, unordered. Taking the nearer child first (by `closest8`'s vote)
                // measured slower: dense_field_100k, 640×360, 1 thread, min of 8 frames, three
                // alternating rounds: shadow 16.5–21.6 → 24.4–29.0 ms, with 6.12 → 6.19 node
                // visits per ray (the blockers of this field are not nearer the origin).
                let (_, mr) = slab8(ray, &nodes[l + 1].bounds(), tmax);
                if simd::any(simd::and(mr, open)) {
                    stack.set(sp, (l + 1) as u32);
                    sp += 1;
                }
                let (_, ml) = slab8(ray, &nodes[l].bounds(), tmax);
                if simd::any(simd::and(ml, open)) {
                    stack.set(sp, l as u32);
                    sp += 1;
                }
            }
        }
        blocked
    }
}
