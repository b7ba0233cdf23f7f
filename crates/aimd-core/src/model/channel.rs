//! Faults between the control unit and the agents: bits that get lost (independently, in
//! bursts, or a whole step's together) and agents that hear the broadcast late.
//!
//! The control unit still sends one bit per resource per step and its count of bits sent
//! stays the communication cost. Only a 1-bit (a capacity event) can be missed: an agent
//! that misses it behaves as if there was no event and increases. Every fault is drawn from
//! the run's seed with counter-based draws, so runs stay bit-reproducible on any number of
//! threads.

use crate::error::{AimdError, Result};
use crate::model::tagged::Variants;
use serde::{Deserialize, Serialize};

/// How bits get lost on their way to the agents.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case", deny_unknown_fields)]
pub enum Loss {
    /// Every bit arrives (the paper's channel).
    #[default]
    #[serde(deserialize_with = "no_loss")]
    None,
    /// Each agent misses each event bit with probability `p`, independently.
    Independent {
        /// Loss probability in `[0, 1]`.
        p: f64,
    },
    /// Each agent misses all the bits it hears at a step together with probability `p`,
    /// independently of other agents and steps: a lost broadcast frame, which carries every
    /// resource's bit of the step at once.
    PerStep {
        /// Probability in `[0, 1]` that an agent hears nothing at a step.
        p: f64,
    },
    /// Gilbert-Elliott: each agent's link is in a good or a bad state, switching with the
    /// given probabilities once per step; a bit is lost with the state's loss rate. The link
    /// starts in the good state.
    GilbertElliott {
        /// Probability of going from good to bad in one step.
        good_to_bad: f64,
        /// Probability of going from bad to good in one step.
        bad_to_good: f64,
        /// Loss rate in the good state.
        loss_good: f64,
        /// Loss rate in the bad state.
        loss_bad: f64,
    },
}

/// Extra feedback delay per agent, on top of the run's common `delay`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case", deny_unknown_fields)]
pub enum ExtraDelay {
    /// Every agent hears the bits with the common delay.
    #[default]
    #[serde(deserialize_with = "no_extra_delay")]
    None,
    /// Agent `i` hears them `steps[i]` steps later than the common delay.
    PerAgent {
        /// One extra delay per agent.
        steps: Vec<usize>,
    },
    /// Each agent's extra delay is drawn once, uniformly from `0..=max`, from the run's seed.
    Uniform {
        /// Largest extra delay.
        max: usize,
    },
}

/// The loss models and their parameters, for the message of a key given to `none`.
pub(crate) static LOSS_VARIANTS: Variants = Variants {
    what: "loss model",
    all: &[
        ("none", &[]),
        ("independent", &["p"]),
        ("per_step", &["p"]),
        (
            "gilbert_elliott",
            &["good_to_bad", "bad_to_good", "loss_good", "loss_bad"],
        ),
    ],
};

/// The extra delay models and their parameters, for the message of a key given to `none`.
pub(crate) static DELAY_VARIANTS: Variants = Variants {
    what: "extra_delay model",
    all: &[("none", &[]), ("per_agent", &["steps"]), ("uniform", &["max"])],
};

fn no_loss<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<(), D::Error> {
    LOSS_VARIANTS.none(d, "none")
}

fn no_extra_delay<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<(), D::Error> {
    DELAY_VARIANTS.none(d, "none")
}

/// The channel from the control unit to the agents.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Channel {
    /// Bit loss.
    #[serde(default)]
    pub loss: Loss,
    /// Heterogeneous timing.
    #[serde(default)]
    pub extra_delay: ExtraDelay,
}

/// Largest extra delay accepted (the signal path keeps that many bit vectors).
pub const MAX_EXTRA_DELAY: usize = 100_000;

fn probability(name: &str, v: f64) -> Result<()> {
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(AimdError::parameter(name, v, "a probability in [0, 1]"))
    }
}

impl Channel {
    /// Whether the channel is perfect (no loss, no extra delay): the engine then takes its
    /// fault-free path, which costs nothing extra.
    pub fn is_ideal(&self) -> bool {
        self.loss == Loss::None && self.extra_delay == ExtraDelay::None
    }

    /// Checks the parameters for `n` agents.
    pub fn validate(&self, n: usize) -> Result<()> {
        match &self.loss {
            Loss::None => {}
            Loss::Independent { p } | Loss::PerStep { p } => probability("channel.loss.p", *p)?,
            Loss::GilbertElliott {
                good_to_bad,
                bad_to_good,
                loss_good,
                loss_bad,
            } => {
                probability("channel.loss.good_to_bad", *good_to_bad)?;
                probability("channel.loss.bad_to_good", *bad_to_good)?;
                probability("channel.loss.loss_good", *loss_good)?;
                probability("channel.loss.loss_bad", *loss_bad)?;
            }
        }
        match &self.extra_delay {
            ExtraDelay::None => {}
            ExtraDelay::PerAgent { steps } => {
                if steps.len() != n {
                    return Err(AimdError::input(
                        "channel.extra_delay.steps",
                        format!("{} values given, expected one per agent (n = {n})", steps.len()),
                    ));
                }
                if let Some((i, &d)) = steps.iter().enumerate().find(|(_, d)| **d > MAX_EXTRA_DELAY) {
                    return Err(AimdError::parameter(
                        format!("channel.extra_delay.steps[{i}]"),
                        d,
                        format!("an integer in 0..={MAX_EXTRA_DELAY}"),
                    ));
                }
            }
            ExtraDelay::Uniform { max } => {
                if *max > MAX_EXTRA_DELAY {
                    return Err(AimdError::parameter(
                        "channel.extra_delay.max",
                        max,
                        format!("an integer in 0..={MAX_EXTRA_DELAY}"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The largest extra delay of any agent.
    pub(crate) fn max_extra_delay(&self) -> usize {
        match &self.extra_delay {
            ExtraDelay::None => 0,
            ExtraDelay::PerAgent { steps } => steps.iter().copied().max().unwrap_or(0),
            ExtraDelay::Uniform { max } => *max,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validation_names_the_field() {
        let c = Channel {
            loss: Loss::Independent { p: 1.5 },
            ..Channel::default()
        };
        assert_eq!(
            c.validate(3).unwrap_err().to_string(),
            "channel.loss.p = 1.5 is out of range: expected a probability in [0, 1]"
        );
        let c = Channel {
            extra_delay: ExtraDelay::PerAgent { steps: vec![1, 2] },
            ..Channel::default()
        };
        assert!(c.validate(3).unwrap_err().to_string().contains("n = 3"));
        let c: Channel = toml::from_str("loss = { model = \"per_step\", p = 0.25 }").unwrap();
        assert_eq!(c.loss, Loss::PerStep { p: 0.25 });
        let c = Channel {
            loss: Loss::PerStep { p: -0.5 },
            ..Channel::default()
        };
        assert_eq!(
            c.validate(3).unwrap_err().to_string(),
            "channel.loss.p = -0.5 is out of range: expected a probability in [0, 1]"
        );
        assert!(Channel::default().is_ideal());
        assert!(
            !Channel {
                extra_delay: ExtraDelay::Uniform { max: 0 },
                ..Channel::default()
            }
            .is_ideal()
        );
    }
}
