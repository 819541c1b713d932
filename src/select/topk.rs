//! A bounded heap that keeps the k best neighbours seen so far.
//!
//! "Best" is a total order: higher cosine similarity first, and on equal
//! similarity the lower index, so ties resolve the same way however the search
//! is split into blocks and threads.

/// A neighbour found by the search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbor {
    /// Row of the neighbour in the reference matrix.
    pub index: u32,
    /// Cosine similarity to the query.
    pub similarity: f32,
}

impl Neighbor {
    /// Whether `self` ranks before `other`.
    #[inline]
    pub fn better(self, other: Neighbor) -> bool {
        self.similarity > other.similarity
            || (self.similarity == other.similarity && self.index < other.index)
    }
}

/// The k best neighbours offered so far; the root is the worst of them.
#[derive(Debug, Clone)]
pub(crate) struct TopK {
    k: usize,
    heap: Vec<Neighbor>,
}

impl TopK {
    pub(crate) fn new(k: usize) -> Self {
        TopK {
            k,
            heap: Vec::with_capacity(k),
        }
    }

    /// The similarity a new neighbour must reach to be considered at all:
    /// the worst kept one's when full, −∞ before.
    #[inline]
    pub(crate) fn threshold(&self) -> f32 {
        if self.heap.len() == self.k {
            self.heap.first().map_or(f32::INFINITY, |n| n.similarity)
        } else {
            f32::NEG_INFINITY
        }
    }

    /// Keep `n` if it is among the k best so far.
    #[inline]
    pub(crate) fn offer(&mut self, n: Neighbor) {
        if self.heap.len() < self.k {
            self.heap.push(n);
            self.sift_up(self.heap.len() - 1);
        } else if let Some(&worst) = self.heap.first()
            && n.better(worst)
        {
            self.heap[0] = n;
            self.sift_down(0);
        }
    }

    /// Offer every neighbour of `other`.
    pub(crate) fn merge(&mut self, other: TopK) {
        for n in other.heap {
            self.offer(n);
        }
    }

    /// The kept neighbours, best first.
    pub(crate) fn into_sorted(mut self) -> Vec<Neighbor> {
        // Indices are unique, so `better` is a strict total order here.
        self.heap.sort_unstable_by(|a, b| {
            if a.better(*b) {
                std::cmp::Ordering::Less
            } else if b.better(*a) {
                std::cmp::Ordering::Greater
            } else {
                std::cmp::Ordering::Equal
            }
        });
        self.heap
    }

    fn sift_up(&mut self, mut i: usize) {
        while i > 0 {
            let parent = (i - 1) / 2;
            // The parent must be worse than (or as bad as) its children.
            if self.heap[parent].better(self.heap[i]) {
                self.heap.swap(parent, i);
                i = parent;
            } else {
                break;
            }
        }
    }

    fn sift_down(&mut self, mut i: usize) {
        let len = self.heap.len();
        loop {
            let left = 2 * i + 1;
            if left >= len {
                break;
            }
            let right = left + 1;
            let worse_child = if right < len && self.heap[left].better(self.heap[right]) {
                right
            } else {
                left
            };
            if self.heap[i].better(self.heap[worse_child]) {
                self.heap.swap(i, worse_child);
                i = worse_child;
            } else {
                break;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn n(index: u32, similarity: f32) -> Neighbor {
        Neighbor { index, similarity }
    }

    #[test]
    fn keeps_the_best_and_breaks_ties_by_index() {
        let mut t = TopK::new(3);
        for (i, s) in [0.1, 0.9, 0.5, 0.9, 0.3, 0.5].into_iter().enumerate() {
            t.offer(n(i as u32, s));
        }
        assert_eq!(t.threshold(), 0.5);
        assert_eq!(t.into_sorted(), vec![n(1, 0.9), n(3, 0.9), n(2, 0.5)]);
    }

    #[test]
    fn threshold_is_open_until_full() {
        let mut t = TopK::new(2);
        assert_eq!(t.threshold(), f32::NEG_INFINITY);
        t.offer(n(0, 0.4));
        assert_eq!(t.threshold(), f32::NEG_INFINITY);
        t.offer(n(1, 0.2));
        assert_eq!(t.threshold(), 0.2);
        let empty = TopK::new(0);
        assert_eq!(empty.threshold(), f32::INFINITY);
    }

    proptest! {
        #[test]
        fn matches_a_full_sort_in_any_split(
            sims in proptest::collection::vec(0u8..6, 0..60),
            k in 0usize..10,
            split in 0usize..60,
        ) {
            let all: Vec<Neighbor> = sims.iter().enumerate().map(|(i, &s)| n(i as u32, f32::from(s))).collect();
            let mut expected = all.clone();
            expected.sort_by(|a, b| b.similarity.total_cmp(&a.similarity).then(a.index.cmp(&b.index)));
            expected.truncate(k);
            // Two halves offered in reverse order, then merged: as two threads would.
            let split = split.min(all.len());
            let mut first = TopK::new(k);
            all[split..].iter().rev().for_each(|&x| first.offer(x));
            let mut second = TopK::new(k);
            all[..split].iter().rev().for_each(|&x| second.offer(x));
            first.merge(second);
            prop_assert_eq!(first.into_sorted(), expected);
        }
    }
}
