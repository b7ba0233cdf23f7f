//! The options written as a table with a tag (`control = { policy = "integral", gain = 0.01 }`,
//! `averaging = { kind = "window", steps = 50 }`, a channel's `loss` and `extra_delay` with
//! their `model`): which variants there are and the parameters each takes, so that a key
//! given to a variant without parameters is named with the variants that take it.

use serde::de::{self, Deserializer, MapAccess, Visitor};

/// The variants of one tagged option and the parameters of each.
pub(crate) struct Variants {
    /// The option and its tag as messages name them: `policy`, `averaging kind`, `loss model`.
    pub what: &'static str,
    /// Each variant's name and parameters, as written in the file.
    pub all: &'static [(&'static str, &'static [&'static str])],
}

impl Variants {
    /// Deserializes variant `name`, which takes no parameters, rejecting any key beside its
    /// tag (serde's `deny_unknown_fields` does not reach the unit variants of a tagged enum):
    /// the error names the key, the variant, and the variants that take the key.
    pub fn none<'de, D: Deserializer<'de>>(&'static self, d: D, name: &'static str) -> Result<(), D::Error> {
        d.deserialize_map(NoParameters { of: self, name })
    }

    /// `unknown field `gain`: policy `fixed` takes no parameters; `gain` is a parameter of
    /// policy `integral``.
    pub fn stray(&self, name: &str, key: &str) -> String {
        let what = self.what;
        let owners: Vec<String> = self
            .all
            .iter()
            .filter(|(_, params)| params.contains(&key))
            .map(|(v, _)| format!("`{v}`"))
            .collect();
        let because = if owners.is_empty() {
            let taking: Vec<String> = self
                .all
                .iter()
                .filter(|(_, params)| !params.is_empty())
                .map(|(v, params)| {
                    let params: Vec<String> = params.iter().map(|p| format!("`{p}`")).collect();
                    format!("{what} `{v}` takes {}", params.join(", "))
                })
                .collect();
            format!("no {what} takes `{key}` ({})", taking.join("; "))
        } else {
            format!("`{key}` is a parameter of {what} {}", owners.join(" and "))
        };
        format!("unknown field `{key}`: {what} `{name}` takes no parameters; {because}")
    }
}

struct NoParameters {
    of: &'static Variants,
    name: &'static str,
}

impl<'de> Visitor<'de> for NoParameters {
    type Value = ();

    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} `{}` without parameters", self.of.what, self.name)
    }

    fn visit_unit<E: de::Error>(self) -> Result<(), E> {
        Ok(())
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<(), A::Error> {
        match map.next_key::<String>()? {
            None => Ok(()),
            Some(key) => Err(de::Error::custom(self.of.stray(self.name, &key))),
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::{Averaging, Channel, ControlPolicy, ExtraDelay, Loss};
    use serde::Serialize;

    /// A variant's name and its parameters, sorted.
    type Listed = (String, Vec<String>);

    /// The keys of `value` as serde writes it, less its tag: the parameters of its variant.
    fn keys(value: impl Serialize, tag: &str) -> Listed {
        let v = serde_json::to_value(value).unwrap();
        let map = v.as_object().unwrap();
        let name = map[tag].as_str().unwrap().to_string();
        let mut params: Vec<String> = map.keys().filter(|k| *k != tag).cloned().collect();
        params.sort();
        (name, params)
    }

    /// Every table lists every variant with exactly the parameters serde reads for it.
    #[test]
    fn the_tables_match_the_types() {
        let cases: Vec<(&super::Variants, Vec<Listed>)> = vec![
            (
                &crate::model::control::VARIANTS,
                vec![
                    keys(ControlPolicy::Fixed, "policy"),
                    keys(ControlPolicy::integral(0.01), "policy"),
                ],
            ),
            (
                &crate::model::averaging::VARIANTS,
                vec![
                    keys(Averaging::Full, "kind"),
                    keys(Averaging::Window { steps: 5 }, "kind"),
                    keys(Averaging::Exponential { weight: 0.5 }, "kind"),
                ],
            ),
            (
                &crate::model::channel::LOSS_VARIANTS,
                vec![
                    keys(Loss::None, "model"),
                    keys(Loss::Independent { p: 0.1 }, "model"),
                    keys(Loss::PerStep { p: 0.1 }, "model"),
                    keys(
                        Loss::GilbertElliott {
                            good_to_bad: 0.1,
                            bad_to_good: 0.1,
                            loss_good: 0.0,
                            loss_bad: 0.5,
                        },
                        "model",
                    ),
                ],
            ),
            (
                &crate::model::channel::DELAY_VARIANTS,
                vec![
                    keys(ExtraDelay::None, "model"),
                    keys(ExtraDelay::PerAgent { steps: vec![1] }, "model"),
                    keys(ExtraDelay::Uniform { max: 2 }, "model"),
                ],
            ),
        ];
        for (table, serde_keys) in cases {
            let listed: Vec<Listed> = table
                .all
                .iter()
                .map(|(v, ps)| {
                    let mut ps: Vec<String> = ps.iter().map(|p| p.to_string()).collect();
                    ps.sort();
                    (v.to_string(), ps)
                })
                .collect();
            assert_eq!(listed, serde_keys, "{}", table.what);
        }
    }

    /// A key given to a variant without parameters is named with the variant and the
    /// variants that take it, through serde (the Python front end reads JSON-like dicts).
    #[test]
    fn a_stray_key_names_the_variant_and_who_takes_it() {
        let e = serde_json::from_str::<ControlPolicy>(r#"{"policy": "fixed", "gain": 0.01}"#)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with(
                "unknown field `gain`: policy `fixed` takes no parameters; `gain` is a parameter of policy \
                 `integral`"
            ),
            "{e}"
        );
        let e = serde_json::from_str::<ControlPolicy>(r#"{"policy": "fixed", "gian": 0.01}"#)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(
                "policy `fixed` takes no parameters; no policy takes `gian` (policy `integral` takes `gain`, \
                 `min_threshold`, `max_threshold`)"
            ),
            "{e}"
        );
        let e = serde_json::from_str::<Averaging>(r#"{"kind": "full", "weight": 0.5}"#)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(
                "averaging kind `full` takes no parameters; `weight` is a parameter of averaging kind `exponential`"
            ),
            "{e}"
        );
        let e = serde_json::from_str::<Channel>(r#"{"loss": {"model": "none", "p": 0.5}}"#)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("loss model `none` takes no parameters; `p` is a parameter of loss model `independent`"),
            "{e}"
        );
        let e = serde_json::from_str::<Channel>(r#"{"extra_delay": {"model": "none", "max": 3}}"#)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(
                "extra_delay model `none` takes no parameters; `max` is a parameter of extra_delay model `uniform`"
            ),
            "{e}"
        );
        assert_eq!(
            serde_json::from_str::<ControlPolicy>(r#"{"policy": "fixed"}"#).unwrap(),
            ControlPolicy::Fixed
        );
        assert_eq!(
            serde_json::from_str::<Averaging>(r#"{"kind": "full"}"#).unwrap(),
            Averaging::Full
        );
        assert_eq!(
            serde_json::from_str::<Channel>(r#"{"loss": {"model": "none"}, "extra_delay": {"model": "none"}}"#)
                .unwrap(),
            Channel::default()
        );
    }
}
