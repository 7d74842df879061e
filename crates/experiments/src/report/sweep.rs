//! The paper's Fig. 4 view of an experiment: metrics against the radius of the
//! preference-lacking region.
//!
//! Fig. 4 trains every method on incomplete datasets of one task that differ only in how
//! large the lacking region is, and plots HV, SP and the Return Mismatch against the
//! radius. [`radius_sweeps`] finds such groups among the finished cells by what their
//! evaluation recorded (the data's lacking region, [`EvalSetup::region`]), not by dataset
//! names: cells of one experiment and environment, whose data comes from one source and
//! lacks one L1 ball with the same centre, in at least two radii.
//!
//! [`EvalSetup::region`]: diffmorl_eval::EvalSetup::region

use std::collections::BTreeMap;

use diffmorl_eval::MeanSe;

use super::{FinishedCell, Metric};

/// The metrics a sweep plots, as the paper's Fig. 4 does.
pub const SWEEP_METRICS: [Metric; 3] = [Metric::Hv, Metric::Sp, Metric::RmLacking];

/// One metric of one group of datasets against the lacking region's radius.
#[derive(Debug, Clone, PartialEq)]
pub struct RadiusSweep {
    /// Experiment name.
    pub experiment: String,
    /// Environment id.
    pub env: String,
    /// The lacking ball's centre (a preference).
    pub center: Vec<f64>,
    /// The metric on the vertical axis.
    pub metric: Metric,
    /// The radii of the group, ascending.
    pub radii: Vec<f64>,
    /// One curve per method label (in label order): (radius, mean ± standard error over
    /// the training seeds of the cells' values). A radius where the method has no value
    /// (no cell, or a metric it lacks) is left out.
    pub methods: Vec<(String, Vec<(f64, MeanSe)>)>,
    /// For HV, the behaviour data's HV at every radius ("B" of the tables); empty for the
    /// other metrics.
    pub data: Vec<(f64, f64)>,
}

/// Every [`RadiusSweep`] the cells hold: for each experiment, environment, data source
/// and lacking-ball centre with at least two radii, one sweep per metric of
/// [`SWEEP_METRICS`] that some method has a value of. Cells whose data is complete or
/// lacks several balls are not part of any sweep; cells finished before their dataset's
/// specification was recorded count as one source.
pub fn radius_sweeps(cells: &[FinishedCell]) -> Vec<RadiusSweep> {
    // (experiment, env, source, centre) → radius → label → cells. Radii and centres are
    // keyed by their bits: they come from one experiment file, so equal settings are
    // equal numbers. The source is keyed by its JSON.
    type ByRadius<'a> = BTreeMap<u64, BTreeMap<&'a str, Vec<&'a FinishedCell>>>;
    type Group<'a> = (&'a str, &'a str, String, Vec<u64>);
    let mut groups: BTreeMap<Group, ByRadius> = BTreeMap::new();
    for c in cells {
        let balls = &c.report.setup.region.lacking.balls;
        let [ball] = balls.as_slice() else { continue };
        let center = ball.center.iter().map(|v| v.to_bits()).collect();
        let source = c
            .record
            .dataset
            .as_ref()
            .and_then(|d| serde_json::to_string(&d.source).ok())
            .unwrap_or_default();
        let group = (
            c.record.cell.experiment.as_str(),
            c.report.setup.env_id.as_str(),
            source,
            center,
        );
        groups
            .entry(group)
            .or_default()
            .entry(ball.radius.to_bits())
            .or_default()
            .entry(c.record.cell.label.as_str())
            .or_default()
            .push(c);
    }
    let mut sweeps = Vec::new();
    for ((experiment, env, _, center), by_radius) in groups {
        if by_radius.len() < 2 {
            continue;
        }
        let mut radii: Vec<f64> = by_radius.keys().map(|&b| f64::from_bits(b)).collect();
        radii.sort_by(f64::total_cmp);
        let labels: std::collections::BTreeSet<&str> =
            by_radius.values().flat_map(|m| m.keys().copied()).collect();
        for metric in SWEEP_METRICS {
            let curve = |label: &str| -> Vec<(f64, MeanSe)> {
                radii
                    .iter()
                    .filter_map(|&r| {
                        let values: Vec<f64> = by_radius[&r.to_bits()]
                            .get(label)?
                            .iter()
                            .filter_map(|c| metric.of(&c.report))
                            .collect();
                        MeanSe::of(&values).map(|m| (r, m))
                    })
                    .collect()
            };
            let methods: Vec<(String, Vec<(f64, MeanSe)>)> = labels
                .iter()
                .map(|&l| (l.to_string(), curve(l)))
                .filter(|(_, points)| !points.is_empty())
                .collect();
            if methods.is_empty() {
                continue;
            }
            let data = if metric == Metric::Hv {
                radii
                    .iter()
                    .map(|&r| {
                        let any = by_radius[&r.to_bits()].values().next().expect("a cell");
                        (r, any[0].report.hv_dataset)
                    })
                    .collect()
            } else {
                Vec::new()
            };
            sweeps.push(RadiusSweep {
                experiment: experiment.to_string(),
                env: env.to_string(),
                center: center.iter().map(|&b| f64::from_bits(b)).collect(),
                metric,
                radii: radii.clone(),
                methods,
                data,
            });
        }
    }
    sweeps
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::test_cells::finished;
    use diffmorl_core::{LackingRegion, PreferenceRegion};
    use diffmorl_eval::report::{build_report, EvalSetup};

    /// A finished MO-LQR-2obj cell of `label` whose data lacks the ball around `center`
    /// with `radius`; its returns are `scale` times a fixed front, so HV grows with it.
    fn cell(
        label: &str,
        seed: u64,
        center: [f64; 2],
        radius: Option<f64>,
        scale: f64,
    ) -> FinishedCell {
        let prefs: Vec<Vec<f64>> = (0..=10)
            .map(|i| vec![i as f64 / 10.0, 1.0 - i as f64 / 10.0])
            .collect();
        let lacking = match radius {
            Some(r) => LackingRegion::new(vec![center.to_vec()], vec![r], 2).unwrap(),
            None => LackingRegion::default(),
        };
        let region = PreferenceRegion {
            pref_min: vec![0.0; 2],
            pref_max: vec![1.0; 2],
            lacking,
        };
        let front: Vec<Vec<f64>> = prefs
            .iter()
            .map(|p| vec![-10.0 * (1.0 - p[0]), -10.0 * (1.0 - p[1])])
            .collect();
        let mut setup =
            EvalSetup::for_task("MO-LQR-2obj", label, prefs.clone(), region, front.clone())
                .unwrap();
        // The front itself as the complete data of the Return Mismatch.
        setup.rm_reference_name = Some("complete".into());
        setup.rm_reference_prefs = prefs;
        setup.rm_reference_returns = front.clone();
        let returns = front
            .iter()
            .map(|g| g.iter().map(|v| v * scale).collect())
            .collect();
        let report = build_report(setup, vec![(seed, returns)]).unwrap();
        finished("sweep", &format!("d-{radius:?}"), label, seed, report)
    }

    #[test]
    fn sweeps_average_the_seeds_of_each_radius_in_ascending_order() {
        let c = [0.5, 0.5];
        let cells = vec![
            cell("A", 1, c, Some(0.2), 1.5),
            cell("A", 2, c, Some(0.2), 2.5),
            cell("A", 1, c, Some(0.1), 1.0),
            cell("B", 1, c, Some(0.1), 3.0),
            // Not part of the sweep: complete data, another centre, another experiment.
            cell("A", 1, c, None, 1.0),
            cell("A", 1, [0.3, 0.7], Some(0.1), 1.0),
            {
                let mut other = cell("A", 1, c, Some(0.2), 9.0);
                other.record.cell.experiment = "another".into();
                other
            },
        ];
        let sweeps = radius_sweeps(&cells);
        assert_eq!(sweeps.len(), SWEEP_METRICS.len(), "{sweeps:?}");
        let hv = sweeps.iter().find(|s| s.metric == Metric::Hv).unwrap();
        assert_eq!(hv.experiment, "sweep");
        assert_eq!(hv.center, vec![0.5, 0.5]);
        assert_eq!(hv.radii, vec![0.1, 0.2]);
        let of = |i: usize| cells[i].report.hv.mean;
        assert_eq!(hv.methods[0].0, "A");
        let m = |values: &[f64]| MeanSe::of(values).unwrap();
        assert_eq!(
            hv.methods[0].1,
            vec![(0.1, m(&[of(2)])), (0.2, m(&[of(0), of(1)]))]
        );
        // The two seeds' standard error is half their difference.
        assert!((hv.methods[0].1[1].1.se - (of(0) - of(1)).abs() / 2.0).abs() < 1e-9);
        // B has no cell at radius 0.2: its curve has one point.
        assert_eq!(hv.methods[1], ("B".to_string(), vec![(0.1, m(&[of(3)]))]));
        assert_ne!(
            of(0),
            of(1),
            "the seeds must differ for the mean to be tested"
        );
        assert_eq!(
            hv.data,
            vec![
                (0.1, cells[2].report.hv_dataset),
                (0.2, cells[0].report.hv_dataset)
            ]
        );
        let sp = sweeps.iter().find(|s| s.metric == Metric::Sp).unwrap();
        assert!(sp.data.is_empty());
    }

    #[test]
    fn one_radius_makes_no_sweep() {
        let cells = vec![
            cell("A", 1, [0.5, 0.5], Some(0.1), 1.0),
            cell("B", 1, [0.5, 0.5], Some(0.1), 2.0),
        ];
        assert!(radius_sweeps(&cells).is_empty());
    }

    #[test]
    fn the_report_draws_each_swept_metric_against_the_radius() {
        let c = [0.5, 0.5];
        let cells = vec![
            cell("A", 1, c, Some(0.1), 1.0),
            cell("A", 1, c, Some(0.2), 2.0),
        ];
        let out = tempfile::tempdir().unwrap();
        let written = super::super::write_report(&cells, out.path(), false).unwrap();
        let md = std::fs::read_to_string(&written.markdown).unwrap();
        assert!(
            md.contains("### Against the lacking region's radius"),
            "{md}"
        );
        for metric in ["hv", "sp", "rm-lacking-region"] {
            let name = format!("sweep__mo-lqr-2obj__lacking-0.5-0.5__{metric}-by-radius.png");
            assert!(out.path().join("figures").join(&name).is_file(), "{name}");
            assert!(
                md.contains(&format!("(figures/{name})")),
                "{name} not linked: {md}"
            );
        }
    }
}
