//! The columns of `ipso table pusht`: method, planning model(s), obstacle protocol, the paper's
//! count and the preset each lays over the table's settings, and the directory each writes.

/// A column of the table.
pub struct Column {
    /// Header.
    pub name: &'static str,
    /// `--method`.
    pub method: &'static str,
    /// Planning model (`--model`).
    pub model: &'static str,
    /// Extra models checking the constraint (`--check-models`).
    pub check_models: &'static [&'static str],
    /// `--obstacles`.
    pub obstacles: &'static str,
    /// The reference paper's successes out of 60.
    pub paper: Option<usize>,
    /// The preset the column lays over the table's settings (an extension), if any.
    pub extras: Extras,
}

/// The preset a column lays over the table's settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Extras {
    /// None: the paper's method.
    None,
    /// `ipso_literal`: the paper's method with its objective taken literally (C_π + G).
    Literal,
    /// `pusht_policy_finish`: the finish pick among the policy's draws, CEM never runs (the
    /// control column, an extension).
    Finish,
    /// `pusht_ipso_plus`: the policy-sample variants, the goal term, the finish pick of the
    /// policy's draws and the swept agent check.
    Plus,
    /// `pusht_ipso_plus16`: [`Extras::Plus`] with 16 policy draws per replan instead of 8.
    Plus16,
}

impl Extras {
    /// The preset's name.
    pub fn preset(self) -> Option<&'static str> {
        match self {
            Extras::None => None,
            Extras::Literal => Some("ipso_literal"),
            Extras::Finish => Some("pusht_policy_finish"),
            Extras::Plus => Some("pusht_ipso_plus"),
            Extras::Plus16 => Some("pusht_ipso_plus16"),
        }
    }
}

/// A column with an obstacle sampled by the protocol, with the given planning model.
const fn with_obstacle(
    name: &'static str,
    method: &'static str,
    model: &'static str,
    paper: Option<usize>,
    extras: Extras,
) -> Column {
    Column {
        name,
        method,
        model,
        check_models: &[],
        obstacles: "sampled",
        paper,
        extras,
    }
}

/// The table's columns, left to right.
pub const COLUMNS: [Column; 16] = [
    with_obstacle("Policy", "policy", "full", Some(13), Extras::None),
    with_obstacle("Planner", "planner", "full", Some(0), Extras::None),
    with_obstacle(
        "IPSO (keypoint model)",
        "ipso",
        "full",
        Some(37),
        Extras::None,
    ),
    with_obstacle(
        "IPSO, paper-literal (keypoint model)",
        "ipso",
        "full",
        None,
        Extras::Literal,
    ),
    with_obstacle("PHR", "phr", "full", Some(18), Extras::None),
    with_obstacle("Guided", "guided", "full", Some(8), Extras::None),
    Column {
        name: "Policy, no obstacle",
        method: "policy",
        model: "full",
        check_models: &[],
        obstacles: "none",
        paper: Some(44),
        extras: Extras::None,
    },
    with_obstacle("IPSO (weak model)", "ipso", "weak", Some(21), Extras::None),
    with_obstacle("PHR (weak model)", "phr", "weak", Some(10), Extras::None),
    with_obstacle(
        "IPSO (simulator oracle)",
        "ipso",
        "oracle",
        None,
        Extras::None,
    ),
    with_obstacle("Policy + finish pick", "ipso", "full", None, Extras::Finish),
    with_obstacle("IPSO+ (keypoint model)", "ipso", "full", None, Extras::Plus),
    with_obstacle("IPSO+ (weak model)", "ipso", "weak", None, Extras::Plus),
    with_obstacle(
        "IPSO+ (simulator oracle)",
        "ipso",
        "oracle",
        None,
        Extras::Plus,
    ),
    Column {
        check_models: &["full"],
        ..with_obstacle(
            "IPSO+ (own-data model, full as checker)",
            "ipso",
            OWN_DATA_MODEL,
            None,
            Extras::Plus,
        )
    },
    Column {
        check_models: &["full"],
        ..with_obstacle(
            "IPSO+, 16 draws (own-data model, full as checker)",
            "ipso",
            OWN_DATA_MODEL,
            None,
            Extras::Plus16,
        )
    },
];

/// The keypoint model trained also on IPSO's own trials (`configs/pusht_dynamics_own_data.toml`).
const OWN_DATA_MODEL: &str = "models/pusht_dynamics/own_data";

impl Column {
    /// The output directory of the column's seed `seed`.
    pub fn dir(&self, seed: u64) -> String {
        let extra = match self.extras {
            Extras::None => "",
            Extras::Literal => "-literal",
            Extras::Finish => "-finish",
            Extras::Plus => "-plus",
            Extras::Plus16 => "-plus16",
        };
        // A model directory is named by its last part, checkers after a `+`.
        let short = |m: &str| m.rsplit('/').next().unwrap_or(m).to_string();
        let models: Vec<String> = std::iter::once(self.model)
            .chain(self.check_models.iter().copied())
            .map(short)
            .collect();
        format!(
            "s{seed}/{}{extra}-{}-{}",
            self.method,
            models.join("+"),
            self.obstacles
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cmd::methods::{MethodArgs, Task};

    #[test]
    fn every_column_has_its_own_directory_and_the_plus_columns_their_preset() {
        let mut dirs: Vec<String> = COLUMNS.iter().map(|c| c.dir(0)).collect();
        dirs.sort();
        dirs.dedup();
        assert_eq!(dirs.len(), COLUMNS.len());
        assert_eq!(COLUMNS[2].dir(0), "s0/ipso-full-sampled");
        assert_eq!(COLUMNS[3].dir(1), "s1/ipso-literal-full-sampled");
        assert_eq!(COLUMNS[10].dir(0), "s0/ipso-finish-full-sampled");
        assert_eq!(COLUMNS[12].dir(0), "s0/ipso-plus-weak-sampled");
        assert_eq!(COLUMNS[14].dir(0), "s0/ipso-plus-own_data+full-sampled");
        assert_eq!(COLUMNS[15].dir(0), "s0/ipso-plus16-own_data+full-sampled");
        for c in &COLUMNS {
            let s = MethodArgs {
                preset: c.extras.preset(),
                ..Default::default()
            }
            .resolve(Task::PushT)
            .unwrap();
            // A column is an extension exactly when its preset goes beyond the paper's method
            // (all but the paper-literal objective), and then says so.
            let reference = matches!(c.extras, Extras::None | Extras::Literal);
            assert_eq!(s.extensions().is_empty(), reference, "{}", c.name);
            assert_eq!(
                c.name.starts_with("IPSO+") || c.name.contains("finish pick"),
                !reference
            );
        }
    }
}
