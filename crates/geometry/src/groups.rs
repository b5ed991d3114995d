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
    }
}
