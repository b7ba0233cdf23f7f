//! The channel's state in the engine: each agent's extra delay and link state,
//! and who of a chunk hears a step's bit ([`ChannelView::hear`]). The channel's settings
//! are [`Channel`](crate::Channel) (model/channel.rs).

use crate::control::SignalPath;
use crate::engine::draws::Draws;
use crate::engine::kernel::{CHUNK, Clock};
use crate::model::channel::{Channel, ExtraDelay, Loss};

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
