//! Minimum s-t cut over a 4-connected pixel grid (Boykov-Kolmogorov max-flow), the optimiser
//! behind the click segmenter and the tracker's refinement.
//!
//! Specialised to the grid: a node's four residual capacities live in one array, so there are
//! no edge lists to build per call; at 320x240 a cut takes a few milliseconds. The search trees
//! are reused between augmentations (BK's point) with the timestamp/distance heuristic for
//! adoption, which keeps it far below the worst case on image graphs.

use std::collections::VecDeque;

/// Right, down, left, up: direction `d`'s reverse is `(d + 2) % 4`.
const DIRS: usize = 4;
const NONE: u8 = 255;
const TERMINAL: u8 = 4;
const FREE: u8 = 0;
const SOURCE: u8 = 1;
const SINK: u8 = 2;

/// An s-t graph over a `width x height` grid: the source side is the object.
pub struct GridCut {
    width: usize,
    height: usize,
    /// Residual capacity from node `i` towards its neighbour in direction `d`, at `4 i + d`.
    cap: Vec<f32>,
    /// Source minus sink capacity of each node (BK keeps only the difference).
    terminal: Vec<f32>,
}

impl GridCut {
    /// A grid with no edges.
    pub fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            cap: vec![0.0; width * height * DIRS],
            terminal: vec![0.0; width * height],
        }
    }

    /// Node `i`'s costs: `object_cost` is paid if it ends up object, `background_cost` if not.
    pub fn set_unary(&mut self, i: usize, object_cost: f32, background_cost: f32) {
        self.terminal[i] = background_cost - object_cost;
    }

    /// The cost of cutting between node `i` and its right (`d = 0`) or lower (`d = 1`) neighbour,
    /// in both directions.
    pub fn set_pairwise(&mut self, i: usize, d: usize, weight: f32) {
        if let Some(j) = self.neighbour(i, d) {
            self.cap[i * DIRS + d] = weight;
            self.cap[j * DIRS + (d + 2) % DIRS] = weight;
        }
    }

    fn neighbour(&self, i: usize, d: usize) -> Option<usize> {
        let (x, y) = (i % self.width, i / self.width);
        match d {
            0 if x + 1 < self.width => Some(i + 1),
            1 if y + 1 < self.height => Some(i + self.width),
            2 if x > 0 => Some(i - 1),
            3 if y > 0 => Some(i - self.width),
            _ => None,
        }
    }

    /// The minimum cut: 1 for nodes on the source (object) side, 0 for the others.
    pub fn solve(mut self) -> Vec<u8> {
        let n = self.width * self.height;
        let mut solver = Trees {
            tree: vec![FREE; n],
            parent: vec![NONE; n],
            stamp: vec![0; n],
            dist: vec![0; n],
            time: 1,
            active: VecDeque::new(),
            orphans: Vec::new(),
        };
        for i in 0..n {
            if self.terminal[i] > 0.0 {
                solver.root(i, SOURCE);
            } else if self.terminal[i] < 0.0 {
                solver.root(i, SINK);
            }
        }
        while let Some((p, q)) = solver.grow(&self) {
            solver.time += 1;
            self.augment(&mut solver, p, q);
            solver.adopt(&mut self);
        }
        solver.tree.iter().map(|&t| u8::from(t == SOURCE)).collect()
    }

    /// Pushes the bottleneck along source root .. `p` -> `q` .. sink root.
    fn augment(&mut self, s: &mut Trees, p: usize, q: usize) {
        let d = (0..DIRS)
            .find(|&d| self.neighbour(p, d) == Some(q))
            .unwrap_or(0);
        let mut flow = self.cap[p * DIRS + d];
        // Source side: flow runs parent -> node.
        let mut i = p;
        while s.parent[i] != TERMINAL {
            let pd = s.parent[i] as usize;
            let up = self.neighbour(i, pd).unwrap_or(i);
            flow = flow.min(self.cap[up * DIRS + (pd + 2) % DIRS]);
            i = up;
        }
        flow = flow.min(self.terminal[i]);
        let mut i = q;
        while s.parent[i] != TERMINAL {
            let pd = s.parent[i] as usize;
            flow = flow.min(self.cap[i * DIRS + pd]);
            i = self.neighbour(i, pd).unwrap_or(i);
        }
        flow = flow.min(-self.terminal[i]);

        self.cap[p * DIRS + d] -= flow;
        self.cap[q * DIRS + (d + 2) % DIRS] += flow;
        let mut i = p;
        while s.parent[i] != TERMINAL {
            let pd = s.parent[i] as usize;
            let up = self.neighbour(i, pd).unwrap_or(i);
            self.cap[up * DIRS + (pd + 2) % DIRS] -= flow;
            self.cap[i * DIRS + pd] += flow;
            if self.cap[up * DIRS + (pd + 2) % DIRS] <= 0.0 {
                s.orphan(i);
            }
            i = up;
        }
        self.terminal[i] -= flow;
        if self.terminal[i] <= 0.0 {
            s.orphan(i);
        }
        let mut i = q;
        while s.parent[i] != TERMINAL {
            let pd = s.parent[i] as usize;
            let up = self.neighbour(i, pd).unwrap_or(i);
            self.cap[i * DIRS + pd] -= flow;
            self.cap[up * DIRS + (pd + 2) % DIRS] += flow;
            if self.cap[i * DIRS + pd] <= 0.0 {
                s.orphan(i);
            }
            i = up;
        }
        self.terminal[i] += flow;
        if self.terminal[i] >= 0.0 {
            s.orphan(i);
        }
    }
}

/// BK's search trees: which tree each node is in, its parent's direction, and the heuristics.
struct Trees {
    tree: Vec<u8>,
    /// Direction from a node to its parent, TERMINAL at a root, NONE when free or orphaned.
    parent: Vec<u8>,
    stamp: Vec<u32>,
    dist: Vec<u32>,
    time: u32,
    active: VecDeque<usize>,
    orphans: Vec<usize>,
}

impl Trees {
    fn root(&mut self, i: usize, tree: u8) {
        self.tree[i] = tree;
        self.parent[i] = TERMINAL;
        self.dist[i] = 1;
        self.active.push_back(i);
    }

    fn orphan(&mut self, i: usize) {
        self.parent[i] = NONE;
        self.orphans.push(i);
    }

    /// Grows the trees until they touch: the (source node, sink node) of the touching edge.
    fn grow(&mut self, g: &GridCut) -> Option<(usize, usize)> {
        while let Some(&p) = self.active.front() {
            let t = self.tree[p];
            if t == FREE {
                self.active.pop_front();
                continue;
            }
            for d in 0..DIRS {
                let Some(q) = g.neighbour(p, d) else { continue };
                let residual = if t == SOURCE {
                    g.cap[p * DIRS + d]
                } else {
                    g.cap[q * DIRS + (d + 2) % DIRS]
                };
                if residual <= 0.0 {
                    continue;
                }
                if self.tree[q] == FREE {
                    self.tree[q] = t;
                    self.parent[q] = ((d + 2) % DIRS) as u8;
                    self.stamp[q] = self.stamp[p];
                    self.dist[q] = self.dist[p] + 1;
                    self.active.push_back(q);
                } else if self.tree[q] != t {
                    // Leave p active: it may touch the other tree again after this path.
                    return Some(if t == SOURCE { (p, q) } else { (q, p) });
                }
            }
            self.active.pop_front();
        }
        None
    }

    /// Re-attaches the orphans an augmentation made, or frees them.
    fn adopt(&mut self, g: &mut GridCut) {
        while let Some(p) = self.orphans.pop() {
            let t = self.tree[p];
            let mut best: Option<(u8, u32)> = None;
            for d in 0..DIRS {
                let Some(q) = g.neighbour(p, d) else { continue };
                if self.tree[q] != t {
                    continue;
                }
                let residual = tree_residual(g, t, p, q, d);
                if residual <= 0.0 {
                    continue;
                }
                if let Some(depth) = self.depth(g, q)
                    && best.is_none_or(|(_, b)| depth < b)
                {
                    best = Some((d as u8, depth));
                }
            }
            if let Some((d, depth)) = best {
                self.parent[p] = d;
                self.stamp[p] = self.time;
                self.dist[p] = depth + 1;
                continue;
            }
            // No parent: p leaves its tree; its neighbours may grow into it again.
            for d in 0..DIRS {
                let Some(q) = g.neighbour(p, d) else { continue };
                if self.tree[q] != t {
                    continue;
                }
                let residual = tree_residual(g, t, p, q, d);
                if residual > 0.0 {
                    self.active.push_back(q);
                }
                let qp = self.parent[q];
                if qp != TERMINAL && qp != NONE && g.neighbour(q, qp as usize) == Some(p) {
                    self.orphan(q);
                }
            }
            self.tree[p] = FREE;
        }
    }

    /// Distance from `q` to its terminal if its path reaches one (not through an orphan), marking
    /// the path with the current time so later checks stop early.
    fn depth(&mut self, g: &GridCut, q: usize) -> Option<u32> {
        let mut i = q;
        let mut steps = 0u32;
        let origin = loop {
            if self.stamp[i] == self.time {
                break self.dist[i];
            }
            match self.parent[i] {
                TERMINAL => {
                    self.stamp[i] = self.time;
                    self.dist[i] = 1;
                    break 1;
                }
                NONE => return None,
                pd => {
                    steps += 1;
                    i = g.neighbour(i, pd as usize)?;
                }
            }
        };
        let total = origin + steps;
        let mut i = q;
        let mut d = total;
        while self.stamp[i] != self.time {
            self.stamp[i] = self.time;
            self.dist[i] = d;
            d -= 1;
            i = g.neighbour(i, self.parent[i] as usize)?;
        }
        Some(total)
    }
}

/// The residual capacity of the edge between `p` and its neighbour `q` (in direction `d`) that
/// a tree `t` would use to hang `p` under `q`: into `p` for the source tree, out of it for the
/// sink tree.
fn tree_residual(g: &GridCut, t: u8, p: usize, q: usize, d: usize) -> f32 {
    if t == SOURCE {
        g.cap[q * DIRS + (d + 2) % DIRS]
    } else {
        g.cap[p * DIRS + d]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force over every labelling of a tiny grid.
    fn energy(g: &GridCut, labels: &[u8], unary: &[(f32, f32)]) -> f32 {
        let mut e = 0.0;
        for (i, &l) in labels.iter().enumerate() {
            e += if l == 1 { unary[i].0 } else { unary[i].1 };
            for d in 0..2 {
                if let Some(j) = g.neighbour(i, d)
                    && labels[j] != l
                {
                    e += g.cap[i * DIRS + d];
                }
            }
        }
        e
    }

    #[test]
    fn the_cut_is_the_minimum_energy_labelling_of_random_grids() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..200 {
            let (w, h) = (rng.random_range(1..=4), rng.random_range(1..=3));
            let n = w * h;
            let mut g = GridCut::new(w, h);
            let unary: Vec<(f32, f32)> = (0..n)
                .map(|_| (rng.random_range(0..6) as f32, rng.random_range(0..6) as f32))
                .collect();
            for (i, &(o, b)) in unary.iter().enumerate() {
                g.set_unary(i, o, b);
                for d in 0..2 {
                    g.set_pairwise(i, d, rng.random_range(0..4) as f32);
                }
            }
            let best = (0..1u32 << n)
                .map(|bits| {
                    let l: Vec<u8> = (0..n).map(|i| ((bits >> i) & 1) as u8).collect();
                    energy(&g, &l, &unary)
                })
                .fold(f32::INFINITY, f32::min);
            let probe = GridCut {
                width: w,
                height: h,
                cap: g.cap.clone(),
                terminal: g.terminal.clone(),
            };
            let cut = g.solve();
            assert_eq!(energy(&probe, &cut, &unary), best, "{w}x{h} {unary:?}");
        }
    }
}
