/// Elements `0..n` joined into groups, pair by pair (union–find with path halving): the
/// components a synthetic shape's merged parts form, the parts of a segmentation that are
/// copies of one another.
#[derive(Debug, Clone)]
pub struct DisjointSets {
    parent: Vec<usize>,
}

impl DisjointSets {
    /// Every element in a group of its own.
    pub fn new(n: usize) -> Self {
        Self { parent: (0..n).collect() }
    }

    /// The element that stands for `x`'s group (the same for every member until the next join).
    pub fn find(&mut self, mut x: usize) -> usize {
        while self.parent[x] != x {
            self.parent[x] = self.parent[self.parent[x]];
            x = self.parent[x];
        }
        x
    }

    /// Puts `a` and `b` in one group.
    pub fn join(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        self.parent[ra.max(rb)] = ra.min(rb);
    }

    /// Puts `gone`'s group under `keep`'s, whose root stands for the union: for merges that
    /// must keep one side's name (a region that keeps its neighbour map).
    pub fn join_into(&mut self, keep: usize, gone: usize) {
        let (rk, rg) = (self.find(keep), self.find(gone));
        if rk != rg {
            self.parent[rg] = rk;
        }
    }

    /// Whether `x` stands for its group.
    pub fn is_root(&self, x: usize) -> bool {
        self.parent[x] == x
    }

    /// Each element's group number, the groups numbered from 0 in the order of their first
    /// member (the order of `groups`).
    pub fn labels(&mut self) -> Vec<u32> {
        let mut number: Vec<Option<u32>> = vec![None; self.parent.len()];
        let mut next = 0u32;
        (0..self.parent.len())
            .map(|x| {
                let r = self.find(x);
                *number[r].get_or_insert_with(|| {
                    next += 1;
                    next - 1
                })
            })
            .collect()
    }

    /// Every group as its members in increasing order, the groups in the order of their first
    /// member.
    pub fn groups(&mut self) -> Vec<Vec<usize>> {
        let mut groups: Vec<Vec<usize>> = Vec::new();
        let mut slot: Vec<Option<usize>> = vec![None; self.parent.len()];
        for x in 0..self.parent.len() {
            let r = self.find(x);
            match slot[r] {
                Some(at) => groups[at].push(x),
                None => {
                    slot[r] = Some(groups.len());
                    groups.push(vec![x]);
                }
            }
        }
        groups
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joins_link_groups_directly_and_through_others() {
        let mut sets = DisjointSets::new(6);
        sets.join(4, 1);
        sets.join(1, 5);
        sets.join(0, 3);
        assert_eq!(sets.groups(), vec![vec![0, 3], vec![1, 4, 5], vec![2]]);
        assert_eq!(sets.find(5), sets.find(4));
        assert_ne!(sets.find(2), sets.find(0));
        assert_eq!(sets.labels(), vec![0, 1, 2, 0, 1, 1]);
    }

    #[test]
    fn a_join_into_keeps_the_first_groups_root() {
        let mut sets = DisjointSets::new(5);
        sets.join_into(3, 1);
        assert!(sets.is_root(3) && !sets.is_root(1));
        sets.join_into(4, 3);
        assert_eq!(sets.find(1), 4);
        sets.join_into(4, 1);
        assert_eq!(sets.groups(), vec![vec![0], vec![1, 3, 4], vec![2]]);
    }
}
