//! Connected components of a graph on n points given by a link predicate
//! (union–find with path halving, O(n²) predicate calls).

/// Component index of each of `n` points, numbered from 0 in order of first
/// appearance; i and j share a component when a chain of `linked` pairs
/// joins them.
pub fn components(n: usize, linked: impl Fn(usize, usize) -> bool) -> Vec<usize> {
    fn find(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    let mut parent: Vec<usize> = (0..n).collect();
    for i in 0..n {
        for j in i + 1..n {
            if linked(i, j) {
                let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                if a != b {
                    parent[a] = b;
                }
            }
        }
    }
    let mut label = vec![usize::MAX; n];
    let mut next = 0;
    (0..n)
        .map(|i| {
            let root = find(&mut parent, i);
            if label[root] == usize::MAX {
                label[root] = next;
                next += 1;
            }
            label[root]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn chains_join_and_labels_follow_first_appearance() {
        // 0–2 and 2–4 linked, 1 and 3 alone.
        let c = super::components(5, |i, j| matches!((i, j), (0, 2) | (2, 4)));
        assert_eq!(c, vec![0, 1, 0, 2, 0]);
    }
}
