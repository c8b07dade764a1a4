//! The env's constructor keywords: one table ([`KEYWORDS`]) gives each keyword its name,
//! its kind and the field of [`EnvConfig`] it reads and writes, so that its default is the
//! field's value in [`EnvConfig::default`]. The bindings build their constructor and the
//! defaults they export from the table, and the Python envs their keyword checks; a test of
//! the Python package checks its signatures, stub and docstrings against it. The ranges are
//! checked where they always were, in [`EnvConfig::validate`].
//!
//! A new keyword is a field of [`EnvConfig`] (its default, its check and its place in the
//! fingerprint) and one row here.

use crate::actuator::ActionMode;
use crate::error::{Error, Result};
use crate::named::Named;
use crate::params::{Dynamics, Limits, Params};

use super::config::{
    AutoReset, BoundGait, EnvConfig, GoalReward, RewardAxis, ScoreAxis, ScoreBound,
    MAX_ACTION_DELAY, MAX_SUBSTEPS,
};

/// What a keyword's value is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Physical parameters by name ([`crate::PARAM_NAMES`]); those left out keep Table II.
    Params,
    /// Drive limits by name ([`crate::LIMIT_NAMES`]); those left out keep their defaults.
    Limits,
    /// A relative spread per physical parameter, or none.
    Spread,
    /// One of a named option's names.
    Name(&'static [&'static str]),
    /// A real number.
    Float,
    /// A real number, or none.
    OptionalFloat,
    /// An integer in `[min, max]`.
    Int {
        /// The smallest accepted.
        min: u64,
        /// The largest accepted.
        max: u64,
    },
    /// An integer in `[min, max]`, or none.
    OptionalInt {
        /// The smallest accepted.
        min: u64,
        /// The largest accepted.
        max: u64,
    },
}

impl Kind {
    /// The kind's name, as the bindings export it.
    pub fn label(self) -> &'static str {
        match self {
            Kind::Params => "params",
            Kind::Limits => "limits",
            Kind::Spread => "spread",
            Kind::Name(_) => "name",
            Kind::Float => "float",
            Kind::OptionalFloat => "optional float",
            Kind::Int { .. } => "int",
            Kind::OptionalInt { .. } => "optional int",
        }
    }
}

/// A keyword's value.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// Of [`Kind::Params`].
    Params(Params),
    /// Of [`Kind::Limits`].
    Limits(Limits),
    /// Of [`Kind::Spread`].
    Spread(Option<Params>),
    /// Of [`Kind::Name`].
    Name(String),
    /// Of [`Kind::Float`].
    Float(f64),
    /// Of [`Kind::OptionalFloat`].
    OptionalFloat(Option<f64>),
    /// Of [`Kind::Int`].
    Int(u64),
    /// Of [`Kind::OptionalInt`].
    OptionalInt(Option<u64>),
}

/// One constructor keyword.
#[derive(Clone, Copy)]
pub struct Keyword {
    /// The keyword's name (the field's).
    pub name: &'static str,
    /// What its value is.
    pub kind: Kind,
    /// Whether it says how a batch ends and restarts episodes rather than what an env is
    /// (the Python envs take these two from Gymnasium's conventions: a single env from its
    /// `TimeLimit` wrapper and no autoreset, a vector env from its own arguments).
    pub episodes: bool,
    /// Whether it belongs to the goal-reaching task (the goal envs take these; the nominal
    /// envs do not).
    pub goal: bool,
    get: fn(&EnvConfig) -> Value,
    set: fn(&mut EnvConfig, Value) -> Result<()>,
}

impl std::fmt::Debug for Keyword {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Keyword")
            .field("name", &self.name)
            .field("kind", &self.kind)
            .field("episodes", &self.episodes)
            .field("goal", &self.goal)
            .finish_non_exhaustive()
    }
}

impl Keyword {
    /// The keyword's value in `cfg`.
    pub fn get(&self, cfg: &EnvConfig) -> Value {
        (self.get)(cfg)
    }

    /// Sets the keyword's field of `cfg` to `value`; a value of another kind, or a name the
    /// option does not have, is an error naming the keyword, and `cfg` is left as it was.
    pub fn set(&self, cfg: &mut EnvConfig, value: Value) -> Result<()> {
        (self.set)(cfg, value)
    }

    /// The keyword's default: its value in [`EnvConfig::default`].
    pub fn default_value(&self) -> Value {
        self.get(&EnvConfig::default())
    }
}

/// The keyword called `name`, if there is one.
pub fn keyword(name: &str) -> Option<&'static Keyword> {
    KEYWORDS.iter().find(|k| k.name == name)
}

/// The refusal of a value that is not of the keyword's kind (or, for an integer, outside
/// its range).
fn refused(field: &'static str, kind: Kind, v: Value) -> Error {
    let range = match kind {
        Kind::Int { min, max } | Kind::OptionalInt { min, max } => format!(" in [{min}, {max}]"),
        _ => String::new(),
    };
    Error::InvalidOption {
        field,
        message: format!(
            "expected a value of kind {:?}{range}, got {v:?}",
            kind.label()
        ),
    }
}

/// Sets a named option's field to the value of a name (an unknown name is the option's own
/// error, listing its names).
fn set_named<T: Named>(field: &mut T, name: &'static str, v: Value) -> Result<()> {
    match v {
        Value::Name(s) => {
            *field = T::from_name(&s)?;
            Ok(())
        }
        other => Err(refused(name, Kind::Name(T::LABELS), other)),
    }
}

/// A keyword of the goal-reaching task.
const fn goal(k: Keyword) -> Keyword {
    Keyword { goal: true, ..k }
}

macro_rules! kw {
    // a keyword whose value is the field's own type (the kind and the value's variant have
    // the same name)
    ($name:literal, $field:ident, $kind:ident, $episodes:literal) => {
        Keyword {
            name: $name,
            kind: Kind::$kind,
            episodes: $episodes,
            goal: false,
            get: |c| Value::$kind(c.$field),
            set: |c, v| match v {
                Value::$kind(x) => {
                    c.$field = x;
                    Ok(())
                }
                other => Err(refused($name, Kind::$kind, other)),
            },
        }
    };
    // a named option
    ($name:literal, $field:ident, named $t:ty, $episodes:literal) => {
        Keyword {
            name: $name,
            kind: Kind::Name(<$t as Named>::LABELS),
            episodes: $episodes,
            goal: false,
            get: |c| Value::Name(c.$field.name().to_string()),
            set: |c, v| set_named(&mut c.$field, $name, v),
        }
    };
    // an integer in [min, max] (`optional`: or none)
    ($name:literal, $field:ident, int $t:ty, $min:expr, $max:expr, $episodes:literal) => {
        Keyword {
            name: $name,
            kind: Kind::Int {
                min: $min,
                max: $max,
            },
            episodes: $episodes,
            goal: false,
            get: |c| Value::Int(c.$field as u64),
            set: |c, v| match v {
                Value::Int(x) if ($min..=$max).contains(&x) => {
                    c.$field = x as $t;
                    Ok(())
                }
                other => Err(refused(
                    $name,
                    Kind::Int {
                        min: $min,
                        max: $max,
                    },
                    other,
                )),
            },
        }
    };
    ($name:literal, $field:ident, optional int, $min:expr, $max:expr, $episodes:literal) => {
        Keyword {
            name: $name,
            kind: Kind::OptionalInt {
                min: $min,
                max: $max,
            },
            episodes: $episodes,
            goal: false,
            get: |c| Value::OptionalInt(c.$field),
            set: |c, v| match v {
                Value::OptionalInt(x) if x.is_none_or(|x| ($min..=$max).contains(&x)) => {
                    c.$field = x;
                    Ok(())
                }
                other => Err(refused(
                    $name,
                    Kind::OptionalInt {
                        min: $min,
                        max: $max,
                    },
                    other,
                )),
            },
        }
    };
}

/// Every constructor keyword of an env, in the order of the Python envs' signatures (those
/// of `episodes` last).
pub static KEYWORDS: &[Keyword] = &[
    kw!("params", params, Params, false),
    kw!("limits", limits, Limits, false),
    kw!("dynamics", dynamics, named Dynamics, false),
    kw!("dt", dt, Float, false),
    kw!("substeps", substeps, int u32, 1, MAX_SUBSTEPS as u64, false),
    kw!("action_mode", action_mode, named ActionMode, false),
    kw!("reward_axis", reward_axis, named RewardAxis, false),
    kw!("heading_tau", heading_tau, Float, false),
    kw!("ctrl_cost_weight", ctrl_cost_weight, Float, false),
    kw!("reset_noise_scale", reset_noise_scale, Float, false),
    kw!("phase_clock", phase_clock, OptionalFloat, false),
    kw!("domain_randomization", domain_randomization, Spread, false),
    kw!("score_from", score_from, OptionalFloat, false),
    kw!("min_bound", min_bound, OptionalFloat, false),
    kw!("score_axis", score_axis, named ScoreAxis, false),
    kw!("score_bound", score_bound, named ScoreBound, false),
    kw!("bound_gait", bound_gait, named BoundGait, false),
    kw!("phi_offset", phi_offset, Float, false),
    kw!("phi_offset_spread", phi_offset_spread, Float, false),
    kw!("backlash", backlash, Float, false),
    kw!("obs_noise", obs_noise, Float, false),
    kw!(
        "action_delay",
        action_delay,
        int u32,
        0,
        MAX_ACTION_DELAY as u64,
        false
    ),
    goal(kw!("goal_reward", goal_reward, named GoalReward, false)),
    goal(kw!("goal_min_distance", goal_min_distance, Float, false)),
    goal(kw!("goal_max_distance", goal_max_distance, Float, false)),
    goal(kw!("goal_radius", goal_radius, Float, false)),
    kw!("max_episode_steps", max_episode_steps, optional int, 1, u64::MAX, true),
    kw!("autoreset_mode", autoreset, named AutoReset, true),
];

#[cfg(test)]
mod tests {
    use super::*;

    /// A value of the keyword's kind other than its default (and valid on its own).
    fn other_value(k: &Keyword) -> Value {
        match (k.kind, k.default_value()) {
            (Kind::Params, Value::Params(p)) => Value::Params(Params {
                m1: p.m1 * 1.5,
                ..p
            }),
            (Kind::Limits, Value::Limits(l)) => Value::Limits(Limits {
                phid_max: l.phid_max * 0.5,
                ..l
            }),
            (Kind::Spread, Value::Spread(None)) => {
                Value::Spread(Some(Params::from_array([0.05; 12])))
            }
            (Kind::Name(names), Value::Name(n)) => {
                Value::Name(names.iter().find(|x| **x != n).unwrap().to_string())
            }
            (Kind::Float, Value::Float(x)) => Value::Float(x * 2.0 + 1.0),
            (Kind::OptionalFloat, Value::OptionalFloat(None)) => Value::OptionalFloat(Some(2.0)),
            (Kind::Int { min, max }, Value::Int(x)) => {
                Value::Int(if x < max { x + 1 } else { min })
            }
            (Kind::OptionalInt { .. }, Value::OptionalInt(Some(x))) => {
                Value::OptionalInt(Some(x + 1))
            }
            (kind, v) => panic!("{}: default {v:?} is not of kind {kind:?}", k.name),
        }
    }

    #[test]
    fn names_are_unique_and_episode_keywords_come_last() {
        for (i, k) in KEYWORDS.iter().enumerate() {
            assert!(KEYWORDS[..i].iter().all(|j| j.name != k.name), "{}", k.name);
            assert!(std::ptr::eq(keyword(k.name).unwrap(), k));
        }
        let first_episodes = KEYWORDS.iter().position(|k| k.episodes).unwrap();
        assert!(KEYWORDS[first_episodes..].iter().all(|k| k.episodes));
        // the goal's keywords together, just before the episodes' ones, none of both kinds
        let first_goal = KEYWORDS.iter().position(|k| k.goal).unwrap();
        assert!(KEYWORDS[first_goal..first_episodes].iter().all(|k| k.goal));
        assert!(KEYWORDS[..first_goal].iter().all(|k| !k.goal));
        assert!(KEYWORDS.iter().all(|k| !(k.goal && k.episodes)));
        assert!(keyword("nonsense").is_none());
    }

    /// Each keyword reaches a field of its own: setting one changes what it reads back and
    /// nothing another keyword reads (so no two rows share a field, and the table's get and
    /// set agree). With the fingerprint (which hashes every field but the autoreset mode):
    /// each keyword but autoreset_mode moves it.
    #[test]
    fn each_keyword_sets_its_own_field() {
        let base = EnvConfig::default();
        for k in KEYWORDS {
            let v = other_value(k);
            let mut c = base;
            k.set(&mut c, v.clone()).unwrap();
            assert_eq!(k.get(&c), v, "{}", k.name);
            for j in KEYWORDS.iter().filter(|j| j.name != k.name) {
                assert_eq!(
                    j.get(&c),
                    j.get(&base),
                    "setting {} moved {}",
                    k.name,
                    j.name
                );
            }
            assert_eq!(
                c.fingerprint() != base.fingerprint(),
                k.name != "autoreset_mode",
                "{}",
                k.name
            );
        }
    }

    #[test]
    fn defaults_are_the_configs_defaults() {
        let d = EnvConfig::default();
        assert_eq!(keyword("dt").unwrap().default_value(), Value::Float(d.dt));
        assert_eq!(
            keyword("substeps").unwrap().default_value(),
            Value::Int(d.substeps as u64)
        );
        assert_eq!(
            keyword("dynamics").unwrap().default_value(),
            Value::Name("derived".into())
        );
        assert_eq!(
            keyword("max_episode_steps").unwrap().default_value(),
            Value::OptionalInt(Some(1000))
        );
        // a config built from every default through the table is the default config
        let mut c = EnvConfig {
            dt: 1.0,
            heading_tau: 3.0,
            ..EnvConfig::default()
        };
        for k in KEYWORDS {
            k.set(&mut c, k.default_value()).unwrap();
        }
        assert_eq!(c, d);
    }

    #[test]
    fn a_value_of_another_kind_or_an_unknown_name_is_refused_and_changes_nothing() {
        let d = EnvConfig::default();
        let mut c = d;
        let e = keyword("dt")
            .unwrap()
            .set(&mut c, Value::Name("x".into()))
            .unwrap_err();
        assert!(
            e.to_string().contains("dt") && e.to_string().contains("float"),
            "{e}"
        );
        let e = keyword("dynamics")
            .unwrap()
            .set(&mut c, Value::Name("nonsense".into()))
            .unwrap_err();
        assert!(
            e.to_string()
                .contains(r#"invalid dynamics: expected "derived" or "printed", got "nonsense""#),
            "{e}"
        );
        let e = keyword("substeps")
            .unwrap()
            .set(&mut c, Value::Int(MAX_SUBSTEPS as u64 + 1))
            .unwrap_err();
        assert!(
            e.to_string().contains("substeps") && e.to_string().contains("[1, 10000]"),
            "{e}"
        );
        let e = keyword("max_episode_steps")
            .unwrap()
            .set(&mut c, Value::OptionalInt(Some(0)))
            .unwrap_err();
        assert!(e.to_string().contains("max_episode_steps"), "{e}");
        assert_eq!(c, d);
    }
}
