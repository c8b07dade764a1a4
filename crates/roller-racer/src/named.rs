//! Options with names (the strings of the constructor keywords): one table per option gives
//! its parser, its names and the error message that lists them.

use crate::actuator::ActionMode;
use crate::batch::{AutoReset, BoundGait, GoalReward, Kernel, RewardAxis, ScoreAxis, ScoreBound};
use crate::error::{Error, Result};
use crate::params::Dynamics;

/// An option whose values have names.
pub trait Named: Copy + PartialEq + 'static {
    /// The keyword the option is given by.
    const FIELD: &'static str;
    /// Every value with its name, in the order an error message lists them.
    const NAMES: &'static [(&'static str, Self)];
    /// The names alone, in the same order.
    const LABELS: &'static [&'static str];

    /// The value's name.
    fn name(self) -> &'static str {
        Self::NAMES
            .iter()
            .find(|(_, v)| *v == self)
            .map_or("?", |(n, _)| n)
    }

    /// The value of a name, or an error naming the option and the accepted names.
    fn from_name(s: &str) -> Result<Self> {
        Self::NAMES
            .iter()
            .find(|(n, _)| *n == s)
            .map(|(_, v)| *v)
            .ok_or_else(|| Error::InvalidOption {
                field: Self::FIELD,
                message: format!("expected {}, got {s:?}", listed(Self::NAMES)),
            })
    }
}

/// `"a"`, `"a" or "b"`, `"a", "b" or "c"`.
fn listed<T>(names: &[(&str, T)]) -> String {
    let q: Vec<String> = names.iter().map(|(n, _)| format!("{n:?}")).collect();
    match q.split_last() {
        Some((last, rest)) if !rest.is_empty() => format!("{} or {last}", rest.join(", ")),
        Some((last, _)) => last.clone(),
        None => String::new(),
    }
}

macro_rules! named {
    ($t:ty, $field:literal, [$(($name:literal, $v:expr)),+ $(,)?]) => {
        impl Named for $t {
            const FIELD: &'static str = $field;
            const NAMES: &'static [(&'static str, Self)] = &[$(($name, $v)),+];
            const LABELS: &'static [&'static str] = &[$($name),+];
        }
        impl std::str::FromStr for $t {
            type Err = Error;
            fn from_str(s: &str) -> Result<Self> {
                <$t as Named>::from_name(s)
            }
        }
    };
}

named!(
    Dynamics,
    "dynamics",
    [
        ("derived", Dynamics::Derived),
        ("printed", Dynamics::Printed)
    ]
);
named!(
    ActionMode,
    "action_mode",
    [
        ("velocity", ActionMode::Velocity),
        ("position", ActionMode::Position)
    ]
);
named!(
    RewardAxis,
    "reward_axis",
    [
        ("mean_heading", RewardAxis::MeanHeading),
        ("fixed", RewardAxis::Fixed),
        ("start_heading", RewardAxis::StartHeading)
    ]
);
named!(
    ScoreAxis,
    "score_axis",
    [
        ("mean_heading", ScoreAxis::MeanHeading),
        ("start_heading", ScoreAxis::StartHeading)
    ]
);
named!(
    ScoreBound,
    "score_bound",
    [
        ("vehicle", ScoreBound::Vehicle),
        ("nominal", ScoreBound::Nominal)
    ]
);
named!(
    BoundGait,
    "bound_gait",
    [
        ("stroke", BoundGait::Stroke),
        ("waisted", BoundGait::Waisted)
    ]
);
named!(
    GoalReward,
    "goal_reward",
    [
        ("none", GoalReward::None),
        ("dense", GoalReward::Dense),
        ("sparse", GoalReward::Sparse),
    ]
);
named!(
    AutoReset,
    "autoreset_mode",
    [
        ("next_step", AutoReset::NextStep),
        ("same_step", AutoReset::SameStep),
        ("disabled", AutoReset::Disabled),
    ]
);
named!(
    Kernel,
    "kernel",
    [
        ("auto", Kernel::Auto),
        ("scalar", Kernel::Scalar),
        ("portable", Kernel::Portable),
        ("avx2", Kernel::Avx2),
    ]
);

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trips<T: Named + std::fmt::Debug>() {
        let labels: Vec<&str> = T::NAMES.iter().map(|(n, _)| *n).collect();
        assert_eq!(labels, T::LABELS);
        for (n, v) in T::NAMES {
            assert_eq!(T::from_name(n).unwrap(), *v);
            assert_eq!(v.name(), *n);
        }
        let e = T::from_name("nonsense").unwrap_err().to_string();
        assert!(e.contains(T::FIELD) && e.contains("\"nonsense\""), "{e}");
        for (n, _) in T::NAMES {
            assert!(e.contains(&format!("{n:?}")), "{e}");
        }
    }

    #[test]
    fn every_name_parses_to_its_value_and_back() {
        round_trips::<Dynamics>();
        round_trips::<ActionMode>();
        round_trips::<RewardAxis>();
        round_trips::<ScoreAxis>();
        round_trips::<ScoreBound>();
        round_trips::<BoundGait>();
        round_trips::<GoalReward>();
        round_trips::<AutoReset>();
        round_trips::<Kernel>();
    }

    #[test]
    fn names_are_listed_as_before() {
        let e = Dynamics::from_name("x").unwrap_err().to_string();
        assert!(
            e.contains(r#"expected "derived" or "printed", got "x""#),
            "{e}"
        );
        let e = AutoReset::from_name("x").unwrap_err().to_string();
        assert!(
            e.contains(r#""next_step", "same_step" or "disabled""#),
            "{e}"
        );
    }
}
