//! A binary BVH over finite primitives of one kind, with fixed-size nodes and primitives
//! permuted into leaf order, so that a leaf is a contiguous SoA range.
//!
//! `build` makes it (binned SAH, parallel), `traverse` walks it (ordered single-ray and 8-wide
//! packet traversal, closest-hit and any-hit); `wide` collapses it into an 8-wide BVH for
//! single rays. The node format knows nothing about spheres: a
//! leaf is a range `[first, first + count)` of whatever primitive arrays the BVH was built over.

pub mod build;
pub mod traverse;
pub mod wide;

use crate::geometry::aabb::Aabb;

pub use build::{BuildParams, build};

/// The deepest tree the traversal stacks can hold. The builder switches to median splits past
/// `build::FORCE_MEDIAN_DEPTH`, which bounds the depth by that plus log2 of the primitive count.
pub const STACK_SIZE: usize = 64;

/// One node: 32 bytes, two per cache line. Children of an interior node are adjacent.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct Node {
    pub min: [f32; 3], // 12 bytes
    /// Interior: index of the left child (the right one is `left_first + 1`). Leaf: first primitive.
    pub left_first: u32, // 4 bytes, total 16
    pub max: [f32; 3], // 12 bytes
    /// Primitives in the leaf; 0 marks an interior node.
    pub count: u32, // 4 bytes, total 32
}

const _: () = assert!(std::mem::size_of::<Node>() == 32);

/// A walk's stack of `N` entries, left uninitialized. Initializing it on every query costs more
/// than a short walk: the packet walk's 64 entries of (node, 8 entry distances) are 4 KB, which
/// LLVM even wrote with 72 scatter instructions per query. Replacing that initialization with
/// this type made million_spheres 11% faster (1 thread, 640×360, min of 10 frames, four
/// alternating rounds: 44.5–45.2 → 40.0–40.5 ms); the wide walks' 449-entry stacks (5.4 KB) were
/// already left uninitialized. Only entries that were written are read: every walk reads below its
/// stack pointer and writes an entry before moving the pointer past it; indices are checked.
pub(crate) struct WalkStack<T: Copy, const N: usize> {
    entries: [std::mem::MaybeUninit<T>; N],
}

impl<T: Copy, const N: usize> WalkStack<T, N> {
    /// A stack whose entry 0 is `first`.
    #[inline(always)]
    pub(crate) fn new(first: T) -> Self {
        let mut s = WalkStack {
            entries: [std::mem::MaybeUninit::uninit(); N],
        };
        s.entries[0].write(first);
        s
    }

    #[inline(always)]
    pub(crate) fn get(&self, i: usize) -> T {
        // SAFETY: the walks read only entries they wrote (see the type's doc).
        unsafe { self.entries[i].assume_init() }
    }

    #[inline(always)]
    pub(crate) fn set(&mut self, i: usize, v: T) {
        self.entries[i].write(v);
    }
}

impl Node {
    pub const EMPTY: Node = Node {
        min: [f32::INFINITY; 3],
        left_first: 0,
        max: [f32::NEG_INFINITY; 3],
        count: 0,
    };

    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.count > 0
    }

    #[inline]
    pub fn bounds(&self) -> Aabb {
        Aabb {
            min: self.min,
            max: self.max,
        }
    }
}

/// Two nodes on one 64-byte cache line: siblings are stored as a pair, so an interior visit,
/// which tests both children, touches one line.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
pub struct NodePair(pub [Node; 2]);

const _: () = assert!(std::mem::size_of::<NodePair>() == 64);

/// A built BVH. Node 0 is the root and node 1 is unused, so that every sibling pair starts at
/// an even index and fills one `NodePair`. An empty BVH has no nodes.
#[derive(Clone, Debug, Default)]
pub struct Bvh {
    pairs: Vec<NodePair>,
    /// Levels from the root to the deepest leaf (a lone leaf root has depth 1).
    pub depth: u32,
    /// Primitives the BVH was built over.
    pub prim_count: usize,
}

impl Bvh {
    /// Wraps nodes laid out with the root at 0, node 1 unused and siblings at even indices.
    pub(crate) fn from_pairs(pairs: Vec<NodePair>, depth: u32, prim_count: usize) -> Bvh {
        Bvh {
            pairs,
            depth,
            prim_count,
        }
    }

    /// All nodes, as a flat slice (`node 1` is padding).
    #[inline]
    pub fn nodes(&self) -> &[Node] {
        // SAFETY: `NodePair` is `repr(C)` around `[Node; 2]` with no padding (size asserted
        // above), so `n` pairs are `2n` contiguous, properly aligned `Node`s.
        unsafe {
            std::slice::from_raw_parts(self.pairs.as_ptr().cast::<Node>(), self.pairs.len() * 2)
        }
    }

    /// Nodes in use (the padding slot after the root is not counted).
    pub fn node_count(&self) -> usize {
        let n = self.pairs.len() * 2;
        n.saturating_sub(if n > 1 { 1 } else { 0 })
    }

    pub fn bytes(&self) -> usize {
        self.pairs.len() * std::mem::size_of::<NodePair>()
    }

    /// The tree's SAH cost in primitive tests per ray that enters the root: every interior node
    /// costs `traversal_cost` and every leaf its primitive count, each weighted by its surface
    /// area relative to the root's (the probability that a random line through the root enters
    /// it). The measure the builder minimizes, so that builds can be compared.
    pub fn sah_cost(&self, params: BuildParams) -> f64 {
        let nodes = self.nodes();
        let Some(root) = nodes.first() else {
            return 0.0;
        };
        let root_area = root.bounds().half_area() as f64;
        if root_area <= 0.0 {
            return root.count as f64;
        }
        let mut cost = 0.0f64;
        let mut stack = vec![0usize];
        while let Some(i) = stack.pop() {
            let n = &nodes[i];
            let area = n.bounds().half_area() as f64 / root_area;
            if n.is_leaf() {
                cost += area * n.count as f64;
            } else {
                cost += area * params.traversal_cost as f64;
                let l = n.left_first as usize;
                stack.extend([l, l + 1]);
            }
        }
        cost
    }

    /// Checks the invariants traversal relies on: every child box lies inside its parent's, every
    /// leaf's primitives lie inside its box, every primitive is in exactly one leaf, and the depth
    /// fits the traversal stack. `prim_bounds` are the primitives' boxes in leaf order.
    pub fn validate(&self, prim_bounds: &[Aabb]) -> Result<(), String> {
        if prim_bounds.len() != self.prim_count {
            return Err(format!(
                "built over {} primitives, validated against {}",
                self.prim_count,
                prim_bounds.len()
            ));
        }
        let nodes = self.nodes();
        if nodes.is_empty() {
            return if self.prim_count == 0 {
                Ok(())
            } else {
                Err("no nodes but primitives".into())
            };
        }
        let mut seen = vec![0u8; self.prim_count];
        let mut max_depth = 0u32;
        let mut reached = 0usize;
        let mut stack = vec![(0usize, 1u32)];
        while let Some((i, depth)) = stack.pop() {
            let node = nodes.get(i).ok_or(format!("node {i} out of range"))?;
            reached += 1;
            if reached > self.node_count() {
                // More visits than nodes: a node is shared or the tree has a cycle.
                return Err(format!("more than {} nodes reached", self.node_count()));
            }
            max_depth = max_depth.max(depth);
            if node.is_leaf() {
                let (first, count) = (node.left_first as usize, node.count as usize);
                if first + count > self.prim_count {
                    return Err(format!("leaf {i} range {first}+{count} out of range"));
                }
                for p in first..first + count {
                    seen[p] += 1;
                    if !node.bounds().contains(&prim_bounds[p]) {
                        return Err(format!("leaf {i} does not contain primitive {p}"));
                    }
                }
            } else {
                let l = node.left_first as usize;
                if l < 2 || !l.is_multiple_of(2) || l + 1 >= nodes.len() {
                    return Err(format!("node {i} has children {l} out of range"));
                }
                for c in [l, l + 1] {
                    if !node.bounds().contains(&nodes[c].bounds()) {
                        return Err(format!("node {i} does not contain child {c}"));
                    }
                    stack.push((c, depth + 1));
                }
            }
        }
        if let Some(p) = seen.iter().position(|&s| s != 1) {
            return Err(format!("primitive {p} reached {} times", seen[p]));
        }
        // Every stored node but the padding slot is in the tree (none left over by the build's
        // layout, none reached twice).
        if reached != self.node_count() {
            return Err(format!(
                "{reached} nodes reached from the root, {} stored",
                self.node_count()
            ));
        }
        if max_depth != self.depth {
            return Err(format!("depth {max_depth}, recorded {}", self.depth));
        }
        if max_depth as usize > STACK_SIZE {
            return Err(format!("depth {max_depth} exceeds stack {STACK_SIZE}"));
        }
        Ok(())
    }
}
