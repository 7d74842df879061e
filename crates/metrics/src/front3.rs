//! The non-dominated set of 3-D points seen so far, for sweeps over a fourth
//! coordinate (the 4-D hypervolume and the 4-D non-dominated filter).

/// Mutually non-dominated 3-D points (maximising), in decreasing z.
///
/// A sweep that visits points in decreasing order of a fourth coordinate keeps
/// the projections of the points seen so far here. A projection dominated by a
/// later one is dropped: whatever it dominates, the later one dominates too, so
/// every query stays exact and the set stays small (on 20 000-point 4-D fronts
/// about a sixth of the points remain).
#[derive(Debug, Default)]
pub(crate) struct Front3 {
    by_z: Vec<[f64; 3]>,
}

impl Front3 {
    /// The points, in decreasing z.
    pub fn by_decreasing_z(&self) -> &[[f64; 3]] {
        &self.by_z
    }

    /// Whether some point is `>= p` in every coordinate. Only points with
    /// z ≥ p_z can be, and they come first.
    pub fn weakly_dominates(&self, p: [f64; 3]) -> bool {
        self.by_z
            .iter()
            .take_while(|q| q[2] >= p[2])
            .any(|q| (q[0] >= p[0]) & (q[1] >= p[1]))
    }

    /// Adds `p`, which no point may weakly dominate, and drops the points it
    /// dominates. O(size).
    pub fn add(&mut self, p: [f64; 3]) {
        let [x, y, z] = p;
        self.by_z
            .retain(|q| !((q[0] <= x) & (q[1] <= y) & (q[2] <= z)));
        let at = self.by_z.partition_point(|q| q[2] >= z);
        self.by_z.insert(at, p);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_only_the_non_dominated_in_decreasing_z() {
        let mut f = Front3::default();
        f.add([1.0, 1.0, 1.0]);
        f.add([3.0, 0.5, 2.0]);
        assert!(f.weakly_dominates([1.0, 1.0, 1.0]));
        assert!(f.weakly_dominates([2.0, 0.5, 0.1]));
        assert!(!f.weakly_dominates([1.5, 1.0, 0.5]));
        // Dominates the first point, which goes.
        f.add([2.0, 2.0, 1.5]);
        assert_eq!(f.by_decreasing_z(), &[[3.0, 0.5, 2.0], [2.0, 2.0, 1.5]]);
    }
}
