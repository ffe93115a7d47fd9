//! Where a photon map's nodes sit in memory (`memory.kd_layout`).
//!
//! The kd-tree is a left-balanced heap: node `i` has children `2i+1` and
//! `2i+2`. The heap order puts each level's nodes side by side, so a
//! root-to-leaf path touches a new cache line at nearly every level. Two
//! other orders keep a path's nodes together: depth-first (a node, then its
//! whole left subtree, then its right one) and van Emde Boas (the top half
//! of the tree's levels, then each subtree below it, recursively). A
//! photon's record moves with its node, so photon `i` sits at slot
//! `slots[i]` of both arrays. The order changes addresses only: the tree,
//! the searches and the image are the same.

use serde::{Deserialize, Serialize};

/// How a photon map's nodes and records are ordered in memory.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum KdLayout {
    /// Heap order: slot `i` holds node `i`.
    #[default]
    Heap,
    /// Preorder: a node, its left subtree, its right subtree.
    DepthFirst,
    /// Van Emde Boas order: the top `floor(h/2)` levels of a subtree of
    /// height `h`, then each subtree hanging below them, recursively.
    Veb,
}

impl KdLayout {
    pub fn name(self) -> &'static str {
        match self {
            KdLayout::Heap => "heap",
            KdLayout::DepthFirst => "depth-first",
            KdLayout::Veb => "veb",
        }
    }
}

/// The slot of each of `n` heap nodes under `layout`, or `None` for the
/// heap order (every node in its own index).
pub fn slots(n: usize, layout: KdLayout) -> Option<Vec<u32>> {
    let mut order = Vec::with_capacity(n);
    match layout {
        KdLayout::Heap => return None,
        KdLayout::DepthFirst => {
            let mut stack = vec![0usize];
            while let Some(i) = stack.pop() {
                if i < n {
                    order.push(i as u32);
                    stack.push(2 * i + 2);
                    stack.push(2 * i + 1);
                }
            }
        }
        KdLayout::Veb => {
            let height = usize::BITS - n.leading_zeros();
            veb(0, height, n, &mut order);
        }
    }
    debug_assert_eq!(order.len(), n);
    let mut slots = vec![0u32; n];
    for (slot, &node) in order.iter().enumerate() {
        slots[node as usize] = slot as u32;
    }
    Some(slots)
}

/// Append the subtree of `root`, `height` levels deep, in van Emde Boas order.
fn veb(root: usize, height: u32, n: usize, order: &mut Vec<u32>) {
    if root >= n || height == 0 {
        return;
    }
    if height == 1 {
        order.push(root as u32);
        return;
    }
    let top = height / 2;
    veb(root, top, n, order);
    // The subtrees below the top part: the descendants `top` levels down.
    let first = (root + 1) * (1 << top) - 1;
    for k in 0..1usize << top {
        if first + k >= n {
            break;
        }
        veb(first + k, height - top, n, order);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn order(n: usize, layout: KdLayout) -> Vec<u32> {
        let slots = slots(n, layout).expect("not the heap");
        let mut order = vec![0u32; n];
        for (node, &slot) in slots.iter().enumerate() {
            order[slot as usize] = node as u32;
        }
        order
    }

    #[test]
    fn depth_first_and_veb_orders_of_a_small_tree() {
        assert_eq!(slots(5, KdLayout::Heap), None);
        // 0 / 1 2 / 3 4 5 6 / 7 8 9
        assert_eq!(
            order(10, KdLayout::DepthFirst),
            [0, 1, 3, 7, 8, 4, 9, 2, 5, 6]
        );
        // Height 4: the top 2 levels (0, 1, 2), then the subtrees of 3, 4,
        // 5 and 6, two levels each.
        assert_eq!(order(10, KdLayout::Veb), [0, 1, 2, 3, 7, 8, 4, 9, 5, 6]);
        // Height 3: the root, then the subtrees of 1 and 2.
        assert_eq!(order(7, KdLayout::Veb), [0, 1, 3, 4, 2, 5, 6]);
    }

    #[test]
    fn every_order_is_a_permutation() {
        for n in [1, 2, 3, 100, 1000, 4097] {
            for layout in [KdLayout::DepthFirst, KdLayout::Veb] {
                let mut o = order(n, layout);
                o.sort();
                assert!(
                    o.iter().enumerate().all(|(i, &v)| v as usize == i),
                    "{n} {layout:?}"
                );
            }
        }
    }
}
