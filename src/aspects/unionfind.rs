//! Union-find with `u32` parents and, for periodic axes, winding offsets.
//!
//! Every node `x` stores its parent and, per periodic axis, the offset (in periods) of its
//! lift to the universal cover relative to its parent's lift. Joining an edge `a -> b` that
//! steps `delta` periods either links two trees (recording the offset), or closes a cycle whose
//! winding vector is `d(a) + delta - d(b)`; a non-zero entry means the component *wraps*
//! around that axis. The cycles closed by a union-find form a basis of the cycle space, so an
//! axis has a winding cycle iff one of them winds along it.
//!
//! Roots are always the smallest index of their set (the larger root is linked below the
//! smaller), so `parent[x] <= x` for every node; [`compact`] uses this to number components in
//! one in-place pass.
//!
//! Offsets are `i16` (wrapping): a winding number that is a multiple of 65536 would be missed,
//! which no grid can produce in practice.

/// Marker for "no component" (blocked nodes).
pub const NONE: u32 = u32::MAX;

/// Largest number of periodic axes.
pub const MAX_PERIODIC: usize = crate::robot::MAX_JOINTS;

/// Winding vector in periods, one entry per periodic axis.
pub type Winding = [i32; MAX_PERIODIC];

/// A union-find over a contiguous index range `base .. base + parent.len()` of a larger array.
pub struct UnionFind<'a> {
    parent: &'a mut [u32],
    off: &'a mut [i16],
    np: usize,
    base: u32,
    stack: Vec<u32>,
}

impl<'a> UnionFind<'a> {
    /// Wrap `parent` (and `off`, `np` entries per node, empty when `np == 0`) covering global
    /// indices `base ..`. Parents must already be initialised (`parent[i] = base + i` for
    /// singletons).
    pub fn new(parent: &'a mut [u32], off: &'a mut [i16], np: usize, base: u32) -> Self {
        debug_assert!(np <= MAX_PERIODIC);
        debug_assert_eq!(off.len(), parent.len() * np);
        UnionFind { parent, off, np, base, stack: Vec::with_capacity(64) }
    }

    #[inline]
    fn p(&self, x: u32) -> u32 {
        self.parent[(x - self.base) as usize]
    }

    /// Root of `x` and the offset of `x` relative to it (zeros when `np == 0`), with path
    /// compression.
    #[inline]
    pub fn find(&mut self, x: u32) -> (u32, Winding) {
        let mut acc = [0i32; MAX_PERIODIC];
        if self.np == 0 {
            // Path halving.
            let mut x = x;
            loop {
                let p = self.p(x);
                if p == x {
                    return (x, acc);
                }
                let g = self.p(p);
                self.parent[(x - self.base) as usize] = g;
                x = g;
            }
        }
        // Fast paths: a root, or a child of a root.
        let p = self.p(x);
        if p == x {
            return (x, acc);
        }
        if self.p(p) == p {
            let i = (x - self.base) as usize;
            for (k, a) in acc.iter_mut().enumerate().take(self.np) {
                *a = self.off[i * self.np + k] as i32;
            }
            return (p, acc);
        }
        self.stack.clear();
        let mut r = x;
        loop {
            let p = self.p(r);
            if p == r {
                break;
            }
            self.stack.push(r);
            r = p;
        }
        let np = self.np;
        while let Some(v) = self.stack.pop() {
            let i = (v - self.base) as usize;
            for (k, a) in acc.iter_mut().enumerate().take(np) {
                *a = a.wrapping_add(self.off[i * np + k] as i32);
                self.off[i * np + k] = *a as i16;
            }
            self.parent[i] = r;
        }
        (r, acc)
    }

    /// Join the edge `a -> b`, along which the lift advances by `delta` periods. Returns the
    /// bit mask (bit `k` = periodic axis `k`) of the winding of the cycle closed, or 0.
    #[inline]
    pub fn union(&mut self, a: u32, b: u32, delta: &Winding) -> u8 {
        let (ra, da) = self.find(a);
        let (rb, db) = self.find(b);
        let np = self.np;
        let mut rel = [0i32; MAX_PERIODIC];
        for k in 0..np {
            rel[k] = (da[k].wrapping_add(delta[k]).wrapping_sub(db[k])) as i16 as i32;
        }
        if ra == rb {
            let mut mask = 0u8;
            for (k, r) in rel.iter().enumerate().take(np) {
                if *r != 0 {
                    mask |= 1 << k;
                }
            }
            return mask;
        }
        // lift(rb) - lift(ra) = rel.
        let (child, parent, sgn) = if ra < rb { (rb, ra, 1) } else { (ra, rb, -1) };
        let i = (child - self.base) as usize;
        self.parent[i] = parent;
        for (k, r) in rel.iter().enumerate().take(np) {
            self.off[i * np + k] = (sgn * r) as i16;
        }
        0
    }
}

/// Replace every parent by its component number, in place: components are numbered in order
/// of their smallest index; nodes for which `is_node(i)` is false (blocked) get [`NONE`].
/// Needs `parent[x] <= x` (roots are minima). Returns the number of components.
pub fn compact(parent: &mut [u32], mut is_node: impl FnMut(usize) -> bool) -> u32 {
    let mut next = 0u32;
    for i in 0..parent.len() {
        let p = parent[i] as usize;
        if p == i {
            parent[i] = if is_node(i) {
                next += 1;
                next - 1
            } else {
                NONE
            };
        } else {
            debug_assert!(p < i);
            // `p` was processed already: parent[p] now holds the number of p's root, because
            // root(p) = root(i) and every ancestor of i has a smaller index. Walk up from p in
            // the original tree is not needed: parent[p] stores the final value.
            parent[i] = parent[p];
        }
    }
    next
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A ring of 10 nodes (periodic, one axis): the cycle winds once.
    #[test]
    fn ring_wraps() {
        let mut parent: Vec<u32> = (0..10).collect();
        let mut off = vec![0i16; 10];
        let mut uf = UnionFind::new(&mut parent, &mut off, 1, 0);
        let mut mask = 0;
        for i in 0..10u32 {
            let j = (i + 1) % 10;
            let d = if j == 0 { [1, 0, 0, 0, 0, 0] } else { [0; 6] };
            mask |= uf.union(i, j, &d);
        }
        assert_eq!(mask, 1);
        let n = compact(&mut parent, |_| true);
        assert_eq!(n, 1);
    }

    /// A contractible cycle (a square on a 3x3 torus grid) closes with zero winding.
    #[test]
    fn square_does_not_wrap() {
        let mut parent: Vec<u32> = (0..4).collect();
        let mut off = vec![0i16; 8];
        let mut uf = UnionFind::new(&mut parent, &mut off, 2, 0);
        let z = [0; 6];
        assert_eq!(uf.union(0, 1, &z), 0);
        assert_eq!(uf.union(1, 3, &z), 0);
        assert_eq!(uf.union(0, 2, &z), 0);
        assert_eq!(uf.union(2, 3, &z), 0);
    }

    /// Compaction numbers components by their smallest index and skips blocked nodes.
    #[test]
    fn compact_numbers_components() {
        let mut parent: Vec<u32> = (0..6).collect();
        let mut off = vec![];
        let mut uf = UnionFind::new(&mut parent, &mut off, 0, 0);
        let z = [0; 6];
        uf.union(5, 1, &z);
        uf.union(4, 2, &z);
        uf.union(2, 5, &z);
        // {1,2,4,5}, {0}, {3 blocked}
        let n = compact(&mut parent, |i| i != 3);
        assert_eq!(n, 2);
        assert_eq!(parent, vec![0, 1, 1, NONE, 1, 1]);
    }
}
