//! Incomplete datasets (paper §4.1, App. B.2): remove every trajectory whose preference
//! lies in a preference-lacking region.

use diffmorl_core::LackingRegion;

use crate::{DataError, Dataset};

/// Returns the trajectories of `dataset` whose preference is outside every ball of
/// `region`; the result records the union of its old and new lacking regions so that
/// evaluation can later tell interpolation from in-distribution preferences.
pub fn make_incomplete(dataset: &Dataset, region: &LackingRegion) -> Result<Dataset, DataError> {
    let n = dataset.meta().n_objectives;
    for (i, ball) in region.balls.iter().enumerate() {
        if ball.center.len() != n {
            return Err(DataError::Argument(format!(
                "centre {i} has {} components but the dataset has {n} objectives",
                ball.center.len()
            )));
        }
    }
    let mut out = dataset.filter(|t| !region.contains(t.preference));
    if out.is_empty() {
        return Err(DataError::Argument(
            "the lacking region removes every trajectory; use smaller radii".into(),
        ));
    }
    out.meta_mut()
        .lacking
        .balls
        .extend(region.balls.iter().cloned());
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::tests::toy;

    #[test]
    fn removes_exactly_the_balls() {
        // toy(11): ω0 = 0, 0.1, …, 1.
        let d = toy(11);
        let region =
            LackingRegion::new(vec![vec![0.5, 0.5], vec![0.9, 0.1]], vec![0.1, 0.05], 2).unwrap();
        let out = make_incomplete(&d, &region).unwrap();
        let kept: Vec<f64> = out
            .iter()
            .map(|t| (t.preference[0] * 10.0).round())
            .collect();
        // Removes ω0 ∈ [0.4, 0.6] (ε = 0.2 in L1) and ω0 ∈ [0.85, 0.95].
        assert_eq!(kept, vec![0.0, 1.0, 2.0, 3.0, 7.0, 8.0, 10.0]);
        assert_eq!(out.meta().lacking, region);
        // Trajectory content is carried over intact.
        assert_eq!(out.trajectory(4).observations, d.trajectory(7).observations);
    }

    #[test]
    fn wrong_dimension_or_everything_removed() {
        let d = toy(3);
        let r3 = LackingRegion::new(vec![vec![0.3, 0.3, 0.4]], vec![0.1], 3).unwrap();
        assert!(make_incomplete(&d, &r3)
            .unwrap_err()
            .to_string()
            .contains("3 components"));
        let all = LackingRegion::new(vec![vec![0.5, 0.5]], vec![0.5], 2).unwrap();
        assert!(make_incomplete(&d, &all).is_err());
    }
}
