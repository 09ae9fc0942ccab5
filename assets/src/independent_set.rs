//! A large independent set of a conflict graph: the cycled units are as many as the largest
//! set of candidates no two of which conflict, and a greedy pass stops well short of it
//! (58 against 74 on the paper's in-place rule). Iterated local search after Andrade, Resende
//! and Werneck (J. Heuristics 2012): (1,2)-swaps — one vertex out, two in — until none is
//! left, then a seeded perturbation that forces a vertex in. Deterministic: integer work and
//! a fixed seed.

/// A graph on vertices `0..n` as adjacency bit rows.
pub struct ConflictGraph {
    rows: Vec<Vec<u64>>,
    neighbours: Vec<Vec<usize>>,
}

impl ConflictGraph {
    /// The graph of `n` vertices with an edge wherever `conflict(i, j)` (asked for `i < j`).
    pub fn new(n: usize, conflict: impl Fn(usize, usize) -> bool) -> Self {
        let words = n.div_ceil(64);
        let mut rows = vec![vec![0u64; words]; n];
        let mut neighbours = vec![Vec::new(); n];
        for i in 0..n {
            for j in i + 1..n {
                if conflict(i, j) {
                    rows[i][j / 64] |= 1 << (j % 64);
                    rows[j][i / 64] |= 1 << (i % 64);
                    neighbours[i].push(j);
                    neighbours[j].push(i);
                }
            }
        }
        Self { rows, neighbours }
    }

    /// Vertices.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Whether the graph has no vertex.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// Whether `i` and `j` conflict.
    pub fn adjacent(&self, i: usize, j: usize) -> bool {
        self.rows[i][j / 64] >> (j % 64) & 1 == 1
    }

    /// Whether no two of `set` conflict.
    pub fn is_independent(&self, set: &[usize]) -> bool {
        set.iter()
            .enumerate()
            .all(|(k, &i)| set[..k].iter().all(|&j| i != j && !self.adjacent(i, j)))
    }
}

/// SplitMix64: the search's only source of choice.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }

    fn shuffle<T>(&mut self, v: &mut [T]) {
        for i in (1..v.len()).rev() {
            v.swap(i, self.below(i + 1));
        }
    }
}

/// The search's state: the set, and for every vertex how many of its neighbours are in it.
struct Search<'g> {
    graph: &'g ConflictGraph,
    inside: Vec<bool>,
    tight: Vec<u32>,
    size: usize,
}

impl<'g> Search<'g> {
    fn new(graph: &'g ConflictGraph) -> Self {
        let n = graph.len();
        Self {
            graph,
            inside: vec![false; n],
            tight: vec![0; n],
            size: 0,
        }
    }

    fn add(&mut self, v: usize) {
        debug_assert!(!self.inside[v] && self.tight[v] == 0);
        self.inside[v] = true;
        self.size += 1;
        for &w in &self.graph.neighbours[v] {
            self.tight[w] += 1;
        }
    }

    fn remove(&mut self, v: usize) {
        debug_assert!(self.inside[v]);
        self.inside[v] = false;
        self.size -= 1;
        for &w in &self.graph.neighbours[v] {
            self.tight[w] -= 1;
        }
    }

    /// Add every free vertex (no neighbour inside), in `order`.
    fn fill(&mut self, order: &[usize]) {
        for &v in order {
            if !self.inside[v] && self.tight[v] == 0 {
                self.add(v);
            }
        }
    }

    fn members(&self) -> Vec<usize> {
        (0..self.inside.len()).filter(|&v| self.inside[v]).collect()
    }

    /// One (1,2)-swap: a member out, two of its neighbours that only it blocked, and that do
    /// not conflict with each other, in. Whether one was made.
    fn two_improvement(&mut self, rng: &mut Rng, order: &[usize]) -> bool {
        let mut members = self.members();
        rng.shuffle(&mut members);
        for x in members {
            let only_x: Vec<usize> = self.graph.neighbours[x]
                .iter()
                .copied()
                .filter(|&w| self.tight[w] == 1)
                .collect();
            for (k, &a) in only_x.iter().enumerate() {
                if let Some(&b) = only_x[k + 1..]
                    .iter()
                    .find(|&&b| !self.graph.adjacent(a, b))
                {
                    self.remove(x);
                    self.add(a);
                    self.add(b);
                    self.fill(order);
                    return true;
                }
            }
        }
        false
    }
}

/// A large independent set of `graph`, after `iterations` perturbations (seeded by `seed`),
/// starting from the greedy set that takes vertices in `order` (every vertex once). Sorted.
pub fn large_independent_set(
    graph: &ConflictGraph,
    order: &[usize],
    iterations: usize,
    seed: u64,
) -> Vec<usize> {
    let n = graph.len();
    if n == 0 {
        return Vec::new();
    }
    let mut rng = Rng(seed);
    let mut s = Search::new(graph);
    s.fill(order);
    let mut best = s.members();
    let mut shuffled: Vec<usize> = (0..n).collect();
    for _ in 0..iterations {
        while s.two_improvement(&mut rng, order) {}
        if s.size > best.len() {
            best = s.members();
        }
        // Force one vertex in (two, one time in eight), its neighbours out, refill at random.
        let forced = if rng.below(8) == 0 { 2 } else { 1 };
        for _ in 0..forced {
            let outside: Vec<usize> = (0..n).filter(|&v| !s.inside[v]).collect();
            if outside.is_empty() {
                break;
            }
            let v = outside[rng.below(outside.len())];
            for &w in &graph.neighbours[v] {
                if s.inside[w] {
                    s.remove(w);
                }
            }
            s.add(v);
        }
        rng.shuffle(&mut shuffled);
        s.fill(&shuffled);
        // Wandered too far below the best: back to it.
        if s.size + 3 < best.len() {
            for v in s.members() {
                s.remove(v);
            }
            for &v in &best {
                s.add(v);
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cycle_of_five_has_independent_sets_of_two_and_local_search_finds_one() {
        let g = ConflictGraph::new(5, |i, j| (j - i) % 5 == 1 || (j - i) % 5 == 4);
        let s = large_independent_set(&g, &[0, 1, 2, 3, 4], 20, 1);
        assert_eq!(s.len(), 2);
        assert!(g.is_independent(&s));
    }

    #[test]
    fn local_search_beats_a_bad_greedy_start() {
        // A star: greedy from the centre takes it alone; the leaves are the answer.
        let g = ConflictGraph::new(7, |i, _| i == 0);
        let s = large_independent_set(&g, &[0, 1, 2, 3, 4, 5, 6], 10, 3);
        assert_eq!(s, vec![1, 2, 3, 4, 5, 6]);
        assert!(!g.is_independent(&[0, 1]));
    }
}
