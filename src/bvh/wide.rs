//! An 8-wide BVH collapsed from the binary one, walked by one ray at a time: the ray is splatted
//! across the 8 lanes and tested against a node's 8 child boxes in one slab test, and a leaf's
//! (up to 8) primitives are handed to the caller in one call, for a 1-ray × 8-primitive test.
//!
//! The leaves are the binary tree's leaves (same primitive ranges), so the primitive order, and
//! therefore every primitive id, is shared with the binary BVH. Measured slower than the packet
//! walk on the dense field (see `accel::SINGLE_RAY_MAX_LANES`), so it is built only on request.

use super::{Bvh, Node, WalkStack};
use crate::geometry::Hit1;
use crate::geometry::aabb::{Aabb, SlabRay8, reach, slab8_boxes};
use crate::simd::{self, F8, LANES, Vec3x8};

/// Children per node.
pub const WIDTH: usize = LANES;

/// Stack entries the walks hold: a node pushes at most `WIDTH − 1` entries beyond the one it
/// continues with, and the wide tree is no deeper than the binary one (`super::STACK_SIZE`).
pub const WIDE_STACK: usize = (WIDTH - 1) * super::STACK_SIZE + 1;

/// One node: the 8 child boxes in SoA form (one `F8` per bound), then the children. 256 bytes,
/// four cache lines; the slab test reads the first three.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
pub struct WideNode {
    /// `min[axis][slot]`, `max[axis][slot]`. Unused slots hold `Aabb::EMPTY`'s bounds and are
    /// masked out by `slots` (an empty box's slab test would pass: its `±inf` bounds give
    /// `tnear = 0`).
    pub min: [[f32; WIDTH]; 3],
    pub max: [[f32; WIDTH]; 3],
    /// Interior child: its node index. Leaf child: its first primitive.
    pub child: [u32; WIDTH],
    /// Leaf child: its primitive count (1 or more). Interior child: 0.
    pub count: [u32; WIDTH],
    /// Slots in use (slot `i` is bit `i`); used slots come first.
    pub slots: u32,
}

impl WideNode {
    const EMPTY: WideNode = WideNode {
        min: [[f32::INFINITY; WIDTH]; 3],
        max: [[f32::NEG_INFINITY; WIDTH]; 3],
        child: [0; WIDTH],
        count: [0; WIDTH],
        slots: 0,
    };

    pub fn child_bounds(&self, slot: usize) -> Aabb {
        Aabb {
            min: [self.min[0][slot], self.min[1][slot], self.min[2][slot]],
            max: [self.max[0][slot], self.max[1][slot], self.max[2][slot]],
        }
    }

    #[inline]
    fn boxes(&self) -> (Vec3x8, Vec3x8) {
        let v = |a: &[f32; WIDTH]| F8::new(*a);
        (
            Vec3x8::new(v(&self.min[0]), v(&self.min[1]), v(&self.min[2])),
            Vec3x8::new(v(&self.max[0]), v(&self.max[1]), v(&self.max[2])),
        )
    }
}

/// A wide BVH. Node 0 is the root; its slots hold the binary root's children (or the root leaf).
#[derive(Clone, Debug, Default)]
pub struct WideBvh {
    pub nodes: Vec<WideNode>,
    /// Levels from the root node to the deepest wide node.
    pub depth: u32,
    pub prim_count: usize,
    /// Box of everything (the binary root's).
    pub bounds: Option<Aabb>,
}

/// Counters a wide walk adds to (the same meaning as `traverse::WalkStats`).
pub use super::traverse::WalkStats;

impl WideBvh {
    /// Collapses `bvh`: each wide node takes a binary node's two children, then repeatedly opens
    /// its interior child of largest surface area until it has 8 children or only leaves (the
    /// greedy SAH-driven collapse of Wald et al. 2008, "Getting rid of packets").
    pub fn collapse(bvh: &Bvh) -> WideBvh {
        let nodes = bvh.nodes();
        if nodes.is_empty() {
            return WideBvh::default();
        }
        let mut out = WideBvh {
            nodes: Vec::with_capacity(bvh.node_count() / 4 + 1),
            depth: 0,
            prim_count: bvh.prim_count,
            bounds: Some(nodes[0].bounds()),
        };
        out.depth = collapse_rec(nodes, 0, &mut out.nodes);
        out
    }

    pub fn bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<WideNode>()
    }

    /// Checks what the walks rely on: every child box lies inside the box its parent holds for
    /// it (the root's inside `bounds`), every leaf's primitives lie inside its box, every
    /// primitive is in exactly one leaf, and the depth fits `WIDE_STACK`. `prim_bounds` are the
    /// primitives' boxes in leaf order.
    pub fn validate(&self, prim_bounds: &[Aabb]) -> Result<(), String> {
        if prim_bounds.len() != self.prim_count {
            return Err(format!(
                "built over {} primitives, validated against {}",
                self.prim_count,
                prim_bounds.len()
            ));
        }
        let Some(root_box) = self.bounds else {
            return if self.prim_count == 0 && self.nodes.is_empty() {
                Ok(())
            } else {
                Err("no root box but nodes or primitives".into())
            };
        };
        let mut seen = vec![0u8; self.prim_count];
        let mut max_depth = 0u32;
        let mut stack = vec![(0usize, root_box, 1u32)];
        while let Some((i, parent_box, depth)) = stack.pop() {
            let node = self.nodes.get(i).ok_or(format!("node {i} out of range"))?;
            max_depth = max_depth.max(depth);
            let used = node.slots.count_ones() as usize;
            if used == 0 || node.slots != (1u32 << used) - 1 {
                return Err(format!("node {i} has slots {:#b}", node.slots));
            }
            for s in 0..used {
                let b = node.child_bounds(s);
                if !parent_box.contains(&b) {
                    return Err(format!("node {i} slot {s} is not inside its parent's box"));
                }
                let (first, count) = (node.child[s] as usize, node.count[s] as usize);
                if count == 0 {
                    if first <= i {
                        return Err(format!("node {i} slot {s} points back to node {first}"));
                    }
                    stack.push((first, b, depth + 1));
                    continue;
                }
                if first + count > self.prim_count {
                    return Err(format!(
                        "node {i} slot {s}: leaf {first}+{count} out of range"
                    ));
                }
                for p in first..first + count {
                    seen[p] += 1;
                    if !b.contains(&prim_bounds[p]) {
                        return Err(format!("node {i} slot {s} does not contain primitive {p}"));
                    }
                }
            }
        }
        if let Some(p) = seen.iter().position(|&s| s != 1) {
            return Err(format!("primitive {p} reached {} times", seen[p]));
        }
        if max_depth != self.depth {
            return Err(format!("depth {max_depth}, recorded {}", self.depth));
        }
        if (max_depth as usize) * (WIDTH - 1) + 1 > WIDE_STACK {
            return Err(format!("depth {max_depth} exceeds stack {WIDE_STACK}"));
        }
        Ok(())
    }

    /// Closest-hit walk of one f32 ray, nearest child first. `leaf(first, count, hit)` tests the
    /// leaf's primitives (at most 8) and records a closer hit; `hit.t` starts at the ray's
    /// `tmax`. Boxes entered at exactly `hit.t` are still opened, so that a primitive tying with
    /// the current hit can win by the tie rule (`Hit1::closer`), and so are those entered up to
    /// `reach(hit.t)` (`aabb::CULL_SLACK`).
    #[inline]
    pub fn closest1(
        &self,
        ray: &SlabRay8,
        hit: &mut Hit1<f32>,
        stats: &mut WalkStats,
        mut leaf: impl FnMut(usize, usize, &mut Hit1<f32>),
    ) {
        if self.nodes.is_empty() {
            return;
        }
        // Pending children: (child, count, entry distance); `count > 0` marks a leaf.
        let mut stack = WalkStack::<(u32, u32, f32), WIDE_STACK>::new((0, 0, 0.0));
        let mut sp = 1usize;
        while sp > 0 {
            sp -= 1;
            let (child, count, tnear) = stack.get(sp);
            if tnear > reach(hit.t) {
                continue;
            }
            stats.nodes += 1;
            if count > 0 {
                stats.leaves += 1;
                leaf(child as usize, count as usize, hit);
                continue;
            }
            let node = &self.nodes[child as usize];
            let (min, max) = node.boxes();
            let (t, m) = slab8_boxes(ray, min, max, simd::splat(hit.t));
            let mut bits = simd::mask_bits(m) & node.slots;
            if bits == 0 {
                continue;
            }
            let t = simd::to_array(t);
            // Push the entered children farthest first, so the nearest is popped next: an
            // insertion sort of at most 8 into the stack's top.
            let base = sp;
            while bits != 0 {
                let s = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                let e = (node.child[s], node.count[s], t[s]);
                let mut j = sp;
                while j > base && stack.get(j - 1).2 < e.2 {
                    stack.set(j, stack.get(j - 1));
                    j -= 1;
                }
                stack.set(j, e);
                sp += 1;
            }
        }
    }

    /// Any-hit walk of one f32 ray over `(0, tmax)`; `leaf(first, count)` returns true when one
    /// of the leaf's primitives blocks the ray, which ends the walk. Children are taken in slot
    /// order: any-hit needs no distance order.
    #[inline]
    pub fn occluded1(
        &self,
        ray: &SlabRay8,
        tmax: f32,
        stats: &mut WalkStats,
        mut leaf: impl FnMut(usize, usize) -> bool,
    ) -> bool {
        if self.nodes.is_empty() {
            return false;
        }
        let tmax8 = simd::splat(tmax);
        let mut stack = WalkStack::<(u32, u32), WIDE_STACK>::new((0, 0));
        let mut sp = 1usize;
        while sp > 0 {
            sp -= 1;
            let (child, count) = stack.get(sp);
            stats.nodes += 1;
            if count > 0 {
                stats.leaves += 1;
                if leaf(child as usize, count as usize) {
                    return true;
                }
                continue;
            }
            let node = &self.nodes[child as usize];
            let (min, max) = node.boxes();
            let (_, m) = slab8_boxes(ray, min, max, tmax8);
            let mut bits = simd::mask_bits(m) & node.slots;
            while bits != 0 {
                // Highest slot pushed first, so the lowest is taken first.
                let s = 31 - bits.leading_zeros() as usize;
                bits &= !(1 << s);
                stack.set(sp, (node.child[s], node.count[s]));
                sp += 1;
            }
        }
        false
    }
}

/// Builds the wide node for binary node `b` (and its subtree) at the end of `out`; returns the
/// depth of the wide subtree.
fn collapse_rec(nodes: &[Node], b: usize, out: &mut Vec<WideNode>) -> u32 {
    // The children so far and their areas, in a fixed array: a `Vec` per node made the collapse
    // of the 1M-sphere tree cost about a third of the binary build.
    let mut kids = [0usize; WIDTH];
    let mut area = [0.0f32; WIDTH];
    let mut n = 0;
    let add = |k: usize, kids: &mut [usize; WIDTH], area: &mut [f32; WIDTH], n: &mut usize| {
        kids[*n] = k;
        area[*n] = if nodes[k].is_leaf() {
            f32::NEG_INFINITY
        } else {
            nodes[k].bounds().half_area()
        };
        *n += 1;
    };
    if nodes[b].is_leaf() {
        add(b, &mut kids, &mut area, &mut n);
    } else {
        let l = nodes[b].left_first as usize;
        add(l, &mut kids, &mut area, &mut n);
        add(l + 1, &mut kids, &mut area, &mut n);
    }
    while n < WIDTH {
        // The interior child of largest area (leaves carry -inf and are never opened).
        let (i, a) = (0..n).fold((0, f32::NEG_INFINITY), |best, i| {
            if area[i] > best.1 { (i, area[i]) } else { best }
        });
        if a == f32::NEG_INFINITY {
            break;
        }
        let l = nodes[kids[i]].left_first as usize;
        // The opened child's slot takes its left child; its right child goes last.
        n -= 1;
        let last = kids[n];
        if i != n {
            kids[i] = last;
            area[i] = area[n];
        }
        add(l, &mut kids, &mut area, &mut n);
        add(l + 1, &mut kids, &mut area, &mut n);
    }
    let kids = &kids[..n];
    let index = out.len();
    out.push(WideNode::EMPTY);
    let mut node = WideNode::EMPTY;
    let mut depth = 1;
    for (s, &k) in kids.iter().enumerate() {
        let n = &nodes[k];
        for a in 0..3 {
            node.min[a][s] = n.min[a];
            node.max[a][s] = n.max[a];
        }
        if n.is_leaf() {
            node.child[s] = n.left_first;
            node.count[s] = n.count;
        } else {
            node.child[s] = out.len() as u32;
            node.count[s] = 0;
            depth = depth.max(1 + collapse_rec(nodes, k, out));
        }
    }
    node.slots = (1u32 << kids.len()) - 1;
    out[index] = node;
    depth
}
