//! The relations metric of Kümmerle et al., "On measuring the accuracy of SLAM algorithms"
//! (Autonomous Robots 27, 2009).
//!
//! A `.relations` file holds lines `t1 t2 x y z roll pitch yaw`: the pose at `t2` expressed in the
//! frame of the pose at `t1`. For each relation whose two stamps both match a trajectory pose, the
//! error is `(p1^-1 * p2) * relation^-1`; the metric reports its translation (m) and rotation (deg)
//! statistics. Computed in f64.

use rove_engine::math::Pose2;
use std::path::{Path, PathBuf};

/// One relation: the pose at `t2_secs` in the frame of the pose at `t1_secs`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Relation {
    /// First stamp, seconds.
    pub t1_secs: f64,
    /// Second stamp, seconds.
    pub t2_secs: f64,
    /// x of the relative pose, metres.
    pub x_m: f64,
    /// y of the relative pose, metres.
    pub y_m: f64,
    /// Heading of the relative pose (the yaw column), radians.
    pub yaw_rad: f64,
}

/// Errors reading a relations file.
#[derive(Debug, thiserror::Error)]
pub enum RelationsError {
    /// The file could not be read.
    #[error("{path}: cannot read relations")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A line is not `t1 t2 x y z roll pitch yaw`.
    #[error("{path}:{line}: malformed relation (expected `t1 t2 x y z roll pitch yaw`): {reason}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
}

/// Parses relations text; blank lines and `#` comments are skipped. `path` names the source in
/// errors.
pub fn parse_relations(text: &str, path: &Path) -> Result<Vec<Relation>, RelationsError> {
    let mut relations = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let trimmed = line.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let malformed = |reason: String| RelationsError::Malformed {
            path: path.to_path_buf(),
            line: i + 1,
            reason,
        };
        let mut values = [0.0f64; 8];
        let mut count = 0;
        for token in trimmed.split_ascii_whitespace() {
            if count == 8 {
                return Err(malformed(format!(
                    "more than 8 fields ({token:?} is extra)"
                )));
            }
            let value: f64 = token.parse().map_err(|_| {
                malformed(format!("field {} is not a number: {token:?}", count + 1))
            })?;
            if !value.is_finite() {
                return Err(malformed(format!("field {} is not finite", count + 1)));
            }
            values[count] = value;
            count += 1;
        }
        if count < 8 {
            return Err(malformed(format!("{count} fields, need 8")));
        }
        relations.push(Relation {
            t1_secs: values[0],
            t2_secs: values[1],
            x_m: values[2],
            y_m: values[3],
            yaw_rad: values[7],
        });
    }
    Ok(relations)
}

/// Reads a relations file.
pub fn read_relations(path: &Path) -> Result<Vec<Relation>, RelationsError> {
    let text = std::fs::read_to_string(path).map_err(|source| RelationsError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_relations(&text, path)
}

/// Mean, standard deviation and median of a set of values.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Stats {
    /// Mean.
    pub mean: f64,
    /// Standard deviation (population).
    pub std: f64,
    /// Median.
    pub median: f64,
}

impl Stats {
    /// Statistics of `values` (zero when empty).
    pub fn of(values: &[f64]) -> Self {
        if values.is_empty() {
            return Self::default();
        }
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        let mid = sorted.len() / 2;
        let median = if sorted.len() % 2 == 1 {
            sorted[mid]
        } else {
            0.5 * (sorted[mid - 1] + sorted[mid])
        };
        Self {
            mean,
            std: var.sqrt(),
            median,
        }
    }
}

/// The metric over one trajectory.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RelationsMetric {
    /// Relations given.
    pub relations: usize,
    /// Relations whose two stamps both matched a trajectory pose.
    pub matched: usize,
    /// |translation error|, metres.
    pub translation_m: Stats,
    /// |rotation error|, degrees.
    pub rotation_deg: Stats,
    /// Share (0..1) of matched relations with a translation error above 0.5 m.
    pub share_translation_above_half_m: f64,
}

/// A 2D pose in f64: `(x, y, theta)`.
type Pose64 = (f64, f64, f64);

fn compose64(a: Pose64, b: Pose64) -> Pose64 {
    let (s, c) = a.2.sin_cos();
    (
        a.0 + c * b.0 - s * b.1,
        a.1 + s * b.0 + c * b.1,
        wrap64(a.2 + b.2),
    )
}

fn inverse64(a: Pose64) -> Pose64 {
    let (s, c) = a.2.sin_cos();
    (-c * a.0 - s * a.1, s * a.0 - c * a.1, wrap64(-a.2))
}

fn wrap64(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w <= -PI { w + TAU } else { w }
}

/// Finds trajectory poses by stamp: the nearest stamp within a tolerance.
pub struct StampIndex {
    sorted: Vec<(f64, usize)>,
}

impl StampIndex {
    /// An index over `stamps_secs` (any order; NaN stamps are left out).
    pub fn new(stamps_secs: &[f64]) -> Self {
        let mut sorted: Vec<(f64, usize)> = stamps_secs
            .iter()
            .enumerate()
            .filter(|(_, s)| s.is_finite())
            .map(|(i, &s)| (s, i))
            .collect();
        sorted.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        Self { sorted }
    }

    /// The index of the stamp nearest `stamp_secs`, if within `tolerance_secs`; ties go to the
    /// earlier entry.
    pub fn nearest(&self, stamp_secs: f64, tolerance_secs: f64) -> Option<usize> {
        let at = self.sorted.partition_point(|(s, _)| *s < stamp_secs);
        let mut best: Option<(f64, usize)> = None;
        for k in [at.wrapping_sub(1), at] {
            if let Some(&(s, i)) = self.sorted.get(k) {
                let d = (s - stamp_secs).abs();
                if d <= tolerance_secs && best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, i));
                }
            }
        }
        best.map(|(_, i)| i)
    }
}

/// Evaluates a trajectory (`stamps_secs[i]` is the stamp of `poses[i]`) against `relations`,
/// matching each relation stamp to the nearest trajectory stamp within `tolerance_secs`.
pub fn evaluate(
    relations: &[Relation],
    stamps_secs: &[f64],
    poses: &[Pose2],
    tolerance_secs: f64,
) -> RelationsMetric {
    let index = StampIndex::new(stamps_secs);
    let mut translation = Vec::with_capacity(relations.len());
    let mut rotation = Vec::with_capacity(relations.len());
    for relation in relations {
        let (Some(i1), Some(i2)) = (
            index.nearest(relation.t1_secs, tolerance_secs),
            index.nearest(relation.t2_secs, tolerance_secs),
        ) else {
            continue;
        };
        let (Some(p1), Some(p2)) = (poses.get(i1), poses.get(i2)) else {
            continue;
        };
        let p1 = (p1.x as f64, p1.y as f64, p1.theta as f64);
        let p2 = (p2.x as f64, p2.y as f64, p2.theta as f64);
        let estimated = compose64(inverse64(p1), p2);
        let error = compose64(
            estimated,
            inverse64((relation.x_m, relation.y_m, relation.yaw_rad)),
        );
        translation.push((error.0 * error.0 + error.1 * error.1).sqrt());
        rotation.push(error.2.abs().to_degrees());
    }
    let above = translation.iter().filter(|&&t| t > 0.5).count();
    RelationsMetric {
        relations: relations.len(),
        matched: translation.len(),
        translation_m: Stats::of(&translation),
        rotation_deg: Stats::of(&rotation),
        share_translation_above_half_m: if translation.is_empty() {
            0.0
        } else {
            above as f64 / translation.len() as f64
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_reports_line_numbers() {
        let text = "# c\n1.0 2.0 0.5 0.1 0 0 0 0.2\n\n3 4 1 2 0 0 0\n";
        let err = parse_relations(text, Path::new("r.relations")).expect_err("line 4 has 7 fields");
        assert!(
            err.to_string()
                .starts_with("r.relations:4: malformed relation"),
            "{err}"
        );
        let err = parse_relations("1 2 x 0 0 0 0 0\n", Path::new("r")).expect_err("not a number");
        assert!(
            err.to_string().contains("r:1:") && err.to_string().contains("\"x\""),
            "{err}"
        );
        let ok = parse_relations("1.0 2.0 0.5 0.1 0 0 0 0.2\n", Path::new("r")).expect("valid");
        assert_eq!(
            ok,
            vec![Relation {
                t1_secs: 1.0,
                t2_secs: 2.0,
                x_m: 0.5,
                y_m: 0.1,
                yaw_rad: 0.2
            }]
        );
    }

    #[test]
    fn perfect_trajectory_scores_zero_and_offsets_are_measured() {
        let poses = [
            Pose2::new(1.0, 1.0, 0.3),
            Pose2::new(2.0, 1.5, 0.8),
            Pose2::new(2.5, 3.0, 1.8),
        ];
        let stamps = [10.0, 10.2, 10.4];
        let mut relations = Vec::new();
        for (a, b) in [(0usize, 1usize), (1, 2), (0, 2)] {
            let d = poses[a].between(&poses[b]);
            relations.push(Relation {
                t1_secs: stamps[a] + 0.0004,
                t2_secs: stamps[b] - 0.0004,
                x_m: d.x as f64,
                y_m: d.y as f64,
                yaw_rad: d.theta as f64,
            });
        }
        relations.push(Relation {
            t1_secs: 99.0,
            t2_secs: 10.0,
            x_m: 0.0,
            y_m: 0.0,
            yaw_rad: 0.0,
        });
        let metric = evaluate(&relations, &stamps, &poses, 1e-3);
        assert_eq!(metric.relations, 4);
        assert_eq!(
            metric.matched, 3,
            "the relation at t = 99 s matches nothing"
        );
        assert!(
            metric.translation_m.mean < 1e-5 && metric.rotation_deg.mean < 1e-4,
            "{metric:?}"
        );
        // Shift the last pose by 1 m: the two relations ending there have 1 m error.
        let mut shifted = poses;
        shifted[2].x += 1.0;
        let metric = evaluate(&relations, &stamps, &shifted, 1e-3);
        assert!(
            (metric.translation_m.median - 1.0).abs() < 1e-5,
            "{metric:?}"
        );
        assert!((metric.share_translation_above_half_m - 2.0 / 3.0).abs() < 1e-9);
    }

    #[test]
    fn stats_median_even_and_odd() {
        assert_eq!(Stats::of(&[3.0, 1.0, 2.0]).median, 2.0);
        assert_eq!(Stats::of(&[4.0, 1.0, 2.0, 3.0]).median, 2.5);
        assert_eq!(Stats::of(&[]), Stats::default());
    }
}
