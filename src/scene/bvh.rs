//! Building the scene's BVH in bounded time.
//!
//! obvhs's PLOC builder gives the best trees, and pmsim's images and traces
//! are made with them, but it merges only mutual nearest neighbours each
//! round: on input where few are (a fan of slivers sharing one vertex, a
//! pile of near-coincident triangles, triangles growing steadily along a
//! line) each round merges a handful and the build is quadratic (a 100k
//! fan: over a minute). [`build`] predicts that from a simulation of its
//! rounds, and builds such input with median splits
//! instead (`O(n log n)` whatever the input; worse trees, which is all
//! such input deserves).

use std::time::Duration;

use glam::Vec3A;
use obvhs::BvhBuildParams;
use obvhs::aabb::Aabb;
use obvhs::bvh2::Bvh2;
use obvhs::bvh2::node::Bvh2Node;
use obvhs::cwbvh::CwBvh;
use obvhs::cwbvh::builder::build_cwbvh_from_tris;
use obvhs::cwbvh::bvh2_to_cwbvh::bvh2_to_cwbvh;
use obvhs::triangle::Triangle;

/// [triangles] At most this many, PLOC is fast whatever the input (a
/// 4k-triangle fan builds in under 0.1 s).
const PLOC_ALWAYS: usize = 4096;

/// [merges/node] A round of PLOC merging fewer pairs than this fraction of
/// its nodes marks input on which its rounds would not shrink the problem:
/// healthy meshes merge 0.2 to 0.5 a round (the committed scenes: a test).
pub const MIN_ROUND_MERGES: f64 = 0.1;

/// Most primitives per CWBVH leaf: obvhs's cap, as PLOC's build uses it.
const MAX_PRIMS_PER_LEAF: u32 = 3;

/// How a BVH was built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Builder {
    Ploc,
    MedianSplit,
}

/// The scene's BVH, and which builder made it.
pub fn build(prims: &[Triangle]) -> (CwBvh, Builder) {
    if prims.len() <= PLOC_ALWAYS || smallest_round_merges(prims) >= MIN_ROUND_MERGES {
        let bvh = build_cwbvh_from_tris(
            prims,
            BvhBuildParams::medium_build(),
            &mut Duration::default(),
        );
        return (bvh, Builder::Ploc);
    }
    let bvh2 = median_split(prims);
    (
        bvh2_to_cwbvh(&bvh2, MAX_PRIMS_PER_LEAF, true, false),
        Builder::MedianSplit,
    )
}

/// Interleave the low 21 bits of `v` with two zero bits between each.
fn spread(v: u64) -> u64 {
    let mut x = v & 0x1f_ffff;
    x = (x | x << 32) & 0x1f_0000_0000_ffff;
    x = (x | x << 16) & 0x1f_0000_ff00_00ff;
    x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
    x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
    x = (x | x << 2) & 0x1249_2492_4924_9249;
    x
}

/// The smallest fraction of nodes merged in any round of a simulation of
/// PLOC's rounds (see [`MIN_ROUND_MERGES`]), until few enough nodes are
/// left for PLOC to be fast whatever they are: in Morton order of their
/// centres, each node wants the neighbour whose union with it is smaller,
/// and a pair merges when both want each other. Linear: it stops at the
/// first round that merges too few, and the others shrink the nodes by a
/// constant factor.
pub fn smallest_round_merges(prims: &[Triangle]) -> f64 {
    let boxes: Vec<Aabb> = prims.iter().map(|t| t.aabb()).collect();
    let total = boxes.iter().fold(Aabb::empty(), |a, b| a.union(b));
    let extent = (total.max - total.min).max(Vec3A::splat(f32::MIN_POSITIVE));
    let scale = ((1u64 << 21) - 1) as f32;
    let mut keyed: Vec<(u64, u32)> = boxes
        .iter()
        .enumerate()
        .map(|(i, b)| {
            let q =
                ((b.center() - total.min) / extent * scale).clamp(Vec3A::ZERO, Vec3A::splat(scale));
            let code = spread(q.x as u64) | spread(q.y as u64) << 1 | spread(q.z as u64) << 2;
            (code, i as u32)
        })
        .collect();
    keyed.sort_unstable();
    let mut nodes: Vec<Aabb> = keyed.iter().map(|&(_, i)| boxes[i as usize]).collect();
    let mut smallest = 1.0f64;
    while nodes.len() > PLOC_ALWAYS {
        let n = nodes.len();
        let cost = |i: usize| nodes[i].union(&nodes[i + 1]).half_area();
        let mut next = Vec::with_capacity(n);
        let mut previous = f32::INFINITY;
        let mut i = 0;
        while i < n {
            if i + 1 == n {
                next.push(nodes[i]);
                break;
            }
            let c = cost(i);
            let wants_right = previous >= c;
            let next_wants_left = i + 2 >= n || c < cost(i + 1);
            if wants_right && next_wants_left {
                next.push(nodes[i].union(&nodes[i + 1]));
                previous = if i + 2 < n {
                    cost(i + 1)
                } else {
                    f32::INFINITY
                };
                i += 2;
            } else {
                next.push(nodes[i]);
                previous = c;
                i += 1;
            }
        }
        let merged = (n - next.len()) as f64 / n as f64;
        smallest = smallest.min(merged);
        if merged < MIN_ROUND_MERGES {
            break;
        }
        nodes = next;
    }
    smallest
}

/// A BVH2 by median splits: each node's triangles split in half at the
/// median of their centres along the longest axis of the centres' box
/// (`select_nth_unstable`: linear per level), down to one per leaf.
fn median_split(prims: &[Triangle]) -> Bvh2 {
    let boxes: Vec<Aabb> = prims.iter().map(|t| t.aabb()).collect();
    let mut indices: Vec<u32> = (0..prims.len() as u32).collect();
    let mut nodes = vec![Bvh2Node::default(); (2 * prims.len()).saturating_sub(1).max(1)];
    let mut next_node = 1usize;
    let mut max_depth = 1usize;
    // (node, start, end, depth) still to build.
    let mut stack = vec![(0usize, 0usize, prims.len(), 1usize)];
    while let Some((node, start, end, depth)) = stack.pop() {
        max_depth = max_depth.max(depth);
        let span = &mut indices[start..end];
        let bounds = span
            .iter()
            .fold(Aabb::empty(), |a, &i| a.union(&boxes[i as usize]));
        if span.len() == 1 {
            nodes[node] = Bvh2Node::new(bounds, 1, start as u32);
            continue;
        }
        let centres = span.iter().fold(Aabb::empty(), |mut a, &i| {
            a.extend(boxes[i as usize].center());
            a
        });
        let axis = (centres.max - centres.min).max_position();
        let half = span.len() / 2;
        span.select_nth_unstable_by(half, |&a, &b| {
            let (ca, cb) = (
                boxes[a as usize].center()[axis],
                boxes[b as usize].center()[axis],
            );
            ca.total_cmp(&cb).then(a.cmp(&b))
        });
        let left = next_node;
        next_node += 2;
        nodes[node] = Bvh2Node::new(bounds, 0, left as u32);
        stack.push((left, start, start + half, depth + 1));
        stack.push((left + 1, start + half, end, depth + 1));
    }
    Bvh2 {
        nodes,
        primitive_indices: indices,
        max_depth: max_depth.max(obvhs::bvh2::DEFAULT_MAX_STACK_DEPTH),
        ..Bvh2::default()
    }
}
