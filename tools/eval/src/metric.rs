//! The metrics of GRADE's tables (§5 of the paper), each declared once: its name in records
//! and table headers, its unit, which way is better, and its axis label.

use serde::de::{self, MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::collections::BTreeMap;
use std::fmt;

/// One metric. The order of [`Metric::ALL`] is the order of table columns and record keys.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Metric {
    /// Mean absolute error.
    Mae,
    /// Mean absolute relative error.
    AbsRel,
    /// Structural similarity of the normalised depths.
    Ssim,
    /// Learned perceptual distance, only with a user-supplied network.
    Lpips,
    /// Chamfer distance between the back-projected clouds.
    Chamfer,
    /// Modified Hausdorff distance between the back-projected clouds.
    Mhd,
    /// Gradient error of the normalised depths.
    GradientError,
}

impl Metric {
    /// Every metric, in column order.
    pub const ALL: [Metric; 7] = [
        Metric::Mae,
        Metric::AbsRel,
        Metric::Ssim,
        Metric::Lpips,
        Metric::Chamfer,
        Metric::Mhd,
        Metric::GradientError,
    ];

    /// The key in a record and the column of a table.
    pub fn name(self) -> &'static str {
        match self {
            Metric::Mae => "MAE",
            Metric::AbsRel => "AbsRel",
            Metric::Ssim => "SSIM",
            Metric::Lpips => "LPIPS",
            Metric::Chamfer => "CD",
            Metric::Mhd => "MHD",
            Metric::GradientError => "GE",
        }
    }

    /// What a plot calls it, where the abbreviation is not the usual name.
    fn long_name(self) -> &'static str {
        match self {
            Metric::Chamfer => "Chamfer distance",
            Metric::Mhd => "Modified Hausdorff distance",
            Metric::GradientError => "gradient error",
            other => other.name(),
        }
    }

    /// `None` for a ratio or a score without a unit.
    pub fn unit(self) -> Option<&'static str> {
        match self {
            Metric::Mae | Metric::Mhd => Some("m"),
            Metric::Chamfer => Some("m²"),
            Metric::AbsRel | Metric::Ssim | Metric::Lpips | Metric::GradientError => None,
        }
    }

    /// An error or a distance; SSIM, a similarity in [-1, 1], is the one where higher is better.
    pub fn lower_is_better(self) -> bool {
        self != Metric::Ssim
    }

    /// The axis label: the name with its unit, e.g. `Chamfer distance (m²)`.
    pub fn label(self) -> String {
        match self.unit() {
            Some(unit) => format!("{} ({unit})", self.long_name()),
            None => self.long_name().to_string(),
        }
    }

    /// Whether `gradeflow eval` draws its plots. LPIPS is not: without the user's network it
    /// has no values, and the tables already say so.
    pub fn plotted(self) -> bool {
        self != Metric::Lpips
    }

    /// The metric named `name` in a record or on a command line.
    pub fn from_name(name: &str) -> Option<Metric> {
        Metric::ALL.into_iter().find(|m| m.name() == name)
    }
}

impl fmt::Display for Metric {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl Serialize for Metric {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> Deserialize<'de> for Metric {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Metric, D::Error> {
        let name = String::deserialize(d)?;
        Metric::from_name(&name).ok_or_else(|| {
            let known: Vec<&str> = Metric::ALL.iter().map(|m| m.name()).collect();
            de::Error::custom(format!(
                "unknown metric `{name}` (expected one of {})",
                known.join(", ")
            ))
        })
    }
}

/// One value per metric, absent where it was not computed. Written as a map with every
/// metric, `null` for the absent ones, so a reader sees "not computed" rather than nothing.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MetricValues(BTreeMap<Metric, f64>);

impl MetricValues {
    /// The value of `m`, `None` where it was not computed.
    pub fn get(&self, m: Metric) -> Option<f64> {
        self.0.get(&m).copied()
    }

    /// Set `m` to `value`; `None` makes it absent.
    pub fn set(&mut self, m: Metric, value: Option<f64>) {
        match value {
            Some(v) => self.0.insert(m, v),
            None => self.0.remove(&m),
        };
    }

    /// The metrics that have a value, in column order.
    pub fn iter(&self) -> impl Iterator<Item = (Metric, f64)> + '_ {
        self.0.iter().map(|(&m, &v)| (m, v))
    }
}

impl Serialize for MetricValues {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(Metric::ALL.len()))?;
        for m in Metric::ALL {
            map.serialize_entry(&m, &self.get(m))?;
        }
        map.end()
    }
}

impl<'de> Deserialize<'de> for MetricValues {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<MetricValues, D::Error> {
        struct Values;
        impl<'de> Visitor<'de> for Values {
            type Value = MetricValues;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a map from metric names to numbers or null")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<MetricValues, A::Error> {
                let mut values = MetricValues::default();
                while let Some((m, v)) = map.next_entry::<Metric, Option<f64>>()? {
                    values.set(m, v);
                }
                Ok(values)
            }
        }
        d.deserialize_map(Values)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_labels_carry_units() {
        for m in Metric::ALL {
            assert_eq!(Metric::from_name(m.name()), Some(m));
        }
        assert_eq!(Metric::Chamfer.label(), "Chamfer distance (m²)");
        assert_eq!(Metric::Mae.label(), "MAE (m)");
        assert_eq!(Metric::GradientError.label(), "gradient error");
        assert!(!Metric::Ssim.lower_is_better() && Metric::Mhd.lower_is_better());
    }

    #[test]
    fn values_write_every_metric_and_refuse_unknown_ones() {
        let mut v = MetricValues::default();
        v.set(Metric::Mae, Some(0.5));
        v.set(Metric::Ssim, Some(0.9));
        v.set(Metric::Ssim, None);
        let json = serde_json::to_string(&v).unwrap();
        assert_eq!(
            json,
            r#"{"MAE":0.5,"AbsRel":null,"SSIM":null,"LPIPS":null,"CD":null,"MHD":null,"GE":null}"#
        );
        assert_eq!(serde_json::from_str::<MetricValues>(&json).unwrap(), v);
        let err = serde_json::from_str::<MetricValues>(r#"{"MAE":1,"RMSE":2}"#)
            .unwrap_err()
            .to_string();
        assert!(err.contains("unknown metric `RMSE`"), "{err}");
    }
}
