//! Faults between the control unit and the agents: bits that get lost (independently, in
//! bursts, or a whole step's together) and agents that hear the broadcast late.
//!
//! The control unit still sends one bit per resource per step and its count of bits sent
//! stays the communication cost. Only a 1-bit (a capacity event) can be missed: an agent
//! that misses it behaves as if there was no event and increases. Every fault is drawn from
//! the run's seed with counter-based draws, so runs stay bit-reproducible on any number of
//! threads.

use crate::control::SignalPath;
use crate::draws::Draws;
use crate::error::{AimdError, Result};
use crate::kernel::{CHUNK, Clock};
use crate::tagged::Variants;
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

/// Per-agent state of a faulty channel, for the engine's agents: their extra delays and the
/// state of their links (Gilbert-Elliott's, or whether a per-step loss took this step).
#[derive(Debug, Clone)]
pub(crate) struct ChannelState {
    loss: Loss,
    /// Extra delay per agent (empty: none).
    extra: Vec<usize>,
    max_extra: usize,
    /// Link state per agent (`true`: bad): Gilbert-Elliott's chain, or, for a per-step
    /// loss, whether the agent hears nothing at this step.
    bad: Vec<bool>,
    /// Global index of the first agent (the draws are keyed by global agent).
    offset: usize,
    /// Loss and link-state draws, independent of S-AIMD's (stream `m` drives the links).
    draws: Draws,
}

/// How a link's state moves from one step to the next.
#[derive(Clone, Copy)]
enum Link {
    /// Gilbert-Elliott's two-state chain.
    Chain { good_to_bad: f64, bad_to_good: f64 },
    /// Bad with probability `p` at each step, whatever it was.
    Fresh { p: f64 },
}

/// What a chunk needs to know of a faulty channel; shared read-only by all chunks.
#[derive(Clone, Copy)]
pub(crate) struct ChannelView<'a> {
    signal: &'a SignalPath,
    extra: Option<&'a [usize]>,
    loss: &'a Loss,
    bad: &'a [bool],
    draws: &'a Draws,
    /// Global index of the engine's first agent.
    offset: usize,
}

impl ChannelState {
    /// The channel state of global agents `agents` (`None`: a perfect channel, which the
    /// engine's fault-free path handles at no extra cost).
    pub fn new(channel: &Channel, agents: std::ops::Range<usize>, m: usize, seed: u64) -> Option<Self> {
        if channel.is_ideal() {
            return None;
        }
        // Independent of S-AIMD's draws: a different key.
        let draws = Draws::new(seed ^ 0x6A09_E667_F3BC_C908, m + 1);
        let extra = match &channel.extra_delay {
            ExtraDelay::None => Vec::new(),
            ExtraDelay::PerAgent { steps } => steps[agents.clone()].to_vec(),
            ExtraDelay::Uniform { max } => {
                let mut u = vec![0.0; agents.len()];
                draws.fill_uniform(u64::MAX, m, agents.start, &mut u);
                u.iter()
                    .map(|u| ((u * (*max as f64 + 1.0)) as usize).min(*max))
                    .collect()
            }
        };
        Some(Self {
            loss: channel.loss.clone(),
            max_extra: extra.iter().copied().max().unwrap_or(0),
            extra,
            bad: vec![false; agents.len()],
            offset: agents.start,
            draws,
        })
    }

    /// Moves every link one step (stream `m` of the channel's draws, keyed by step and
    /// agent): a Gilbert-Elliott link along its Markov chain; a per-step loss draws afresh
    /// whether the agent loses this step's bits.
    pub fn advance_links(&mut self, step: u64) {
        let next = match self.loss {
            Loss::GilbertElliott {
                good_to_bad,
                bad_to_good,
                ..
            } => Link::Chain {
                good_to_bad,
                bad_to_good,
            },
            Loss::PerStep { p } => Link::Fresh { p },
            Loss::None | Loss::Independent { .. } => return,
        };
        let m = self.draws.streams() - 1;
        let mut u = [0.0f64; CHUNK];
        for (c, bad) in self.bad.chunks_mut(CHUNK).enumerate() {
            let u = &mut u[..bad.len()];
            self.draws.fill_uniform(step, m, self.offset + c * CHUNK, u);
            for (b, &u) in bad.iter_mut().zip(u.iter()) {
                *b = match next {
                    Link::Chain {
                        good_to_bad,
                        bad_to_good,
                    } => {
                        if *b {
                            u >= bad_to_good
                        } else {
                            u < good_to_bad
                        }
                    }
                    Link::Fresh { p } => u < p,
                };
            }
        }
    }

    /// Adds to `heard` the resources whose bits some late agent hears this step (older bits
    /// of the signal path, one per extra delay up to the largest).
    pub fn add_late_bits(&self, signal: &SignalPath, heard: &mut [bool]) {
        for e in 1..=self.max_extra {
            for (h, &b) in heard.iter_mut().zip(signal.deliver_late(e)) {
                *h |= b;
            }
        }
    }

    /// The read-only view the chunks of a step use, with the bits `signal` delivers.
    pub fn view<'a>(&'a self, signal: &'a SignalPath) -> ChannelView<'a> {
        ChannelView {
            signal,
            extra: (!self.extra.is_empty()).then_some(self.extra.as_slice()),
            loss: &self.loss,
            bad: &self.bad,
            draws: &self.draws,
            offset: self.offset,
        }
    }
}

impl ChannelView<'_> {
    /// Which agents of the chunk starting at local agent `lo` hear resource `j`'s event at
    /// `step` (each agent's extra delay, then its losses) into `events`; returns the bits
    /// lost. `u` is scratch for the loss draws.
    #[inline]
    pub fn hear<C: Clock>(&self, j: usize, step: u64, lo: usize, clock: C, events: &mut [bool], u: &mut [f64]) -> u64 {
        for (i, e) in events.iter_mut().enumerate() {
            let extra = self.extra.map_or(0, |d| d[lo + i]);
            *e = self.signal.deliver_late(extra)[j] && clock.active(i);
        }
        let mut lost = 0;
        if *self.loss != Loss::None && events.iter().any(|&e| e) {
            self.draws.fill_uniform(step, j, self.offset + lo, u);
            for (i, (e, &u)) in events.iter_mut().zip(u.iter()).enumerate() {
                let p = match *self.loss {
                    Loss::None => 0.0,
                    Loss::Independent { p } => p,
                    // Drawn once for the step in `advance_links`: all its bits or none.
                    Loss::PerStep { .. } => {
                        if self.bad[lo + i] {
                            1.0
                        } else {
                            0.0
                        }
                    }
                    Loss::GilbertElliott {
                        loss_good, loss_bad, ..
                    } => {
                        if self.bad[lo + i] {
                            loss_bad
                        } else {
                            loss_good
                        }
                    }
                };
                if *e && u < p {
                    *e = false;
                    lost += 1;
                }
            }
        }
        lost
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
