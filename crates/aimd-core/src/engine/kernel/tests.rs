use super::decrease::NoDecrease;

use super::lanes::lane_sum2;
use super::strips::STRIP;
use super::*;

#[test]
fn lane_sum_matches_plain_sum_on_exact_values() {
    let v: Vec<f64> = (0..1037).map(f64::from).collect();
    assert_eq!(lane_sum(&v), 1036.0 * 1037.0 / 2.0);
    assert!(lane_sum(&[1.0, f64::NAN]).is_nan());
}

#[test]
fn lane_sum2_is_two_lane_sums() {
    for n in [0, 1, 7, 8, 9, 21, 60, 2048] {
        let a: Vec<f64> = (0..n).map(|i| 0.1 + (i as f64 * 0.37).sin()).collect();
        let b: Vec<f64> = (0..n + 3).map(|i| 1e-3 * i as f64 + 1.0 / (1.0 + i as f64)).collect();
        let (sa, sb) = lane_sum2(&a, &b);
        assert_eq!(
            (sa.to_bits(), sb.to_bits()),
            (lane_sum(&a).to_bits(), lane_sum(&b[..n]).to_bits()),
            "n = {n}"
        );
    }
}

#[test]
fn zero_average_rule() {
    let mut g = [4.0, 4.0, 4.0];
    let xbar = [2.0, 0.0, 0.0];
    scaling_factors(0.5, &xbar, &mut g, |i| if i == 1 { Some(6.0) } else { None });
    assert_eq!(g, [1.0, 3.0, 1.0]);
}

#[test]
fn clamping_counts() {
    let mut x = [1.0, 1.0, 1.0];
    let mut xb = [1.0, 1.0, 1.0];
    let out = update(
        &mut x,
        &mut xb,
        Everyone,
        0.0,
        Deterministic {
            lambda: &[-0.5, 0.5, 2.0],
            gamma: 1.0,
            beta: 0.5,
            check: false,
        },
        SharedClock::at_step(0),
    );
    assert_eq!(out.clamped, 2);
    assert_eq!(x, [1.0, 0.75, 0.5]);
    assert!(out.bad.is_none());
}

#[test]
fn absent_agents_hold_still_and_ages_are_per_agent() {
    let mut x = [1.0, 0.0, 2.0];
    let mut xb = [1.0, 0.5, 2.0];
    let clock = AgentClocks {
        k: 10.0,
        born: &[0.0, 0.0, 8.0],
        active: &[true, false, true],
    };
    increase(&mut x, &mut xb, 0.5, clock);
    assert_eq!(x, [1.5, 0.0, 2.5]);
    assert_eq!(
        xb,
        [(11.0 * 1.0 + 1.5) * (1.0 / 12.0), 0.5, (3.0 * 2.0 + 2.5) * (1.0 / 4.0)]
    );
    let out = update(
        &mut x,
        &mut xb,
        Everyone,
        0.0,
        Deterministic {
            lambda: &[0.5, f64::NAN, 2.0],
            gamma: 1.0,
            beta: 0.5,
            check: false,
        },
        clock,
    );
    assert_eq!(out.clamped, 1); // the absent agent's lambda is never evaluated
    assert_eq!(x[1], 0.0);
}

#[test]
fn one_update_for_every_rule() {
    // 21 agents: two full lanes of 8 and a remainder of 5.
    let n = 21;
    let x0: Vec<f64> = (0..n).map(|i| 0.1 + i as f64 * 0.37).collect();
    let lam: Vec<f64> = (0..n).map(|i| (i as f64 - 3.0) * 0.07).collect();
    let u: Vec<f64> = (0..n).map(|i| ((i * 7) % 10) as f64 / 10.0).collect();
    let heard: Vec<bool> = (0..n).map(|i| i % 3 != 0).collect();
    let beta: Vec<f64> = (0..n).map(|i| 0.3 + 0.02 * i as f64).collect();
    let clock = SharedClock::at_step(4);
    let mut x = x0.clone();
    let mut xb = vec![1.0; n];
    let rule = Stochastic {
        lambda: &lam,
        gamma: 1.0,
        uniform: &u[..],
        beta: &beta[..],
        check: false,
    };
    let out = update(&mut x, &mut xb, &heard[..], 0.25, rule, clock);
    let mut clamped = 0;
    for i in 0..n {
        let l = lam[i].clamp(0.0, 1.0);
        clamped += u64::from(heard[i] && l != lam[i]);
        let want = if !heard[i] {
            x0[i] + 0.25
        } else if u[i] < l {
            beta[i] * x0[i]
        } else {
            x0[i]
        };
        assert_eq!(x[i], want, "agent {i}");
        assert_eq!(xb[i], (5.0 * 1.0 + want) * (1.0 / 6.0), "agent {i}");
    }
    assert!(clamped > 0 && x.iter().zip(&x0).any(|(a, b)| a < b));
    assert_eq!((out.sum_x, out.clamped), (lane_sum(&x), clamped));
    let mut y = x0.clone();
    let mut yb = vec![1.0; n];
    let out = update(&mut y, &mut yb, Everyone, 0.0, Classic { beta: 0.5 }, clock);
    assert!(y.iter().zip(&x0).all(|(a, b)| *a == 0.5 * b));
    assert_eq!((out.sum_x, out.clamped), (lane_sum(&y), 0));
    let rule = Deterministic {
        lambda: &lam,
        gamma: 1.0,
        beta: 0.5,
        check: false,
    };
    let out = update(&mut y, &mut yb, Everyone, 0.0, rule, clock);
    assert_eq!(
        out.clamped,
        lam.iter().filter(|l| !(0.0..=1.0).contains(*l)).count() as u64
    );
}

/// A chunk's update on demands and averages, by the block path (`true`) or the loop.
type Update<'a> = dyn Fn(&mut [f64], &mut [f64], bool) -> ChunkOut + 'a;

/// The block path (every agent present, hearing the same) and the loop over agents give
/// the same bits: demands, averages, both sums, the clamped count and the error, for
/// every length around the blocks of 8 and 4 and a full chunk, and every rule. The loop
/// runs here on per-agent bits that are all set and ages that are all `k`, which are the
/// same numbers (`1 / (k + 2)` either way).
#[test]
fn blocks_and_the_loop_give_the_same_bits() {
    let lens = (0..=41).chain([59, 60, 61, 63, 64, 2047, CHUNK]);
    for n in lens {
        let x0: Vec<f64> = (0..n).map(|i| 0.1 + (i as f64 * 0.37).sin().abs()).collect();
        let a0: Vec<f64> = (0..n).map(|i| 0.5 + (i as f64 * 0.11).cos().abs()).collect();
        let lam: Vec<f64> = (0..n).map(|i| (i as f64 * 0.73).sin() * 1.4).collect();
        let u: Vec<f64> = (0..n).map(|i| ((i * 7919) % 1000) as f64 / 1000.0).collect();
        let beta: Vec<f64> = (0..n).map(|i| 0.3 + 0.0002 * i as f64).collect();
        let (all, born, k) = (vec![true; n], vec![0.0; n], 7u64);
        let ages = AgentClocks {
            k: k as f64,
            born: &born,
            active: &all,
        };
        let both = |f: &Update<'_>| {
            let (mut x, mut a) = (x0.clone(), a0.clone());
            let fast = f(&mut x, &mut a, true);
            let (mut y, mut b) = (x0.clone(), a0.clone());
            let slow = f(&mut y, &mut b, false);
            let bits = |v: &[f64]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
            assert_eq!((bits(&x), bits(&a)), (bits(&y), bits(&b)), "n = {n}");
            assert_eq!(fast.sum_x.to_bits(), slow.sum_x.to_bits(), "n = {n}");
            assert_eq!(fast.sum_x.to_bits(), lane_sum(&x).to_bits(), "n = {n}");
            assert_eq!((fast.clamped, fast.bad), (slow.clamped, slow.bad), "n = {n}");
            (x, fast)
        };
        let stochastic = Stochastic {
            lambda: &lam,
            gamma: 0.9,
            uniform: &u[..],
            beta: &beta[..],
            check: true,
        };
        let (x, out) = both(&|x, a, fast| {
            if fast {
                update(x, a, Everyone, 0.0, stochastic, SharedClock::at_step(k))
            } else {
                update(x, a, &all[..], 0.0, stochastic, ages)
            }
        });
        let clamped = lam.iter().filter(|l| !(0.0..=1.0).contains(&(0.9 * **l))).count();
        assert_eq!(out.clamped, clamped as u64, "n = {n}");
        assert!(n < 8 || x.iter().zip(&x0).any(|(a, b)| a < b) && x.iter().zip(&x0).any(|(a, b)| a == b));
        let deterministic = Deterministic {
            lambda: &lam,
            gamma: 1.0,
            beta: 0.5,
            check: true,
        };
        both(&|x, a, fast| {
            if fast {
                update(x, a, Everyone, 0.0, deterministic, SharedClock::at_step(k))
            } else {
                update(x, a, &all[..], 0.0, deterministic, ages)
            }
        });
        let none = vec![false; n];
        let (x, _) = both(&|x, a, fast| {
            if fast {
                let clock = SharedClock::at_step(k);
                increase(
                    x,
                    a,
                    0.25,
                    Ewma {
                        inner: clock,
                        weight: 0.05,
                    },
                )
            } else {
                let clock = Ewma {
                    inner: ages,
                    weight: 0.05,
                };
                update(x, a, &none[..], 0.25, NoDecrease, clock)
            }
        });
        assert!(x.iter().zip(&x0).all(|(a, b)| *a == b + 0.25));
    }
}

/// A non-finite factor the kernel checks is the chunk's error, named `gradient` at its
/// agent, before the demand it made non-finite; unchecked factors are the caller's and
/// only their effect is reported. Finite factors whose sum overflows are no error.
#[test]
fn checked_factors_are_reported_first() {
    for n in [3, 8, 13, 60] {
        let mut lam = vec![0.5; n];
        lam[n - 2] = f64::NAN;
        let run = |lam: &[f64], check: bool, fast: bool| {
            let (mut x, mut a) = (vec![1.0; n], vec![1.0; n]);
            let all = vec![true; n];
            let rule = Deterministic {
                lambda: lam,
                gamma: 1.0,
                beta: 0.5,
                check,
            };
            if fast {
                update(&mut x, &mut a, Everyone, 0.0, rule, SharedClock::at_step(0))
            } else {
                update(&mut x, &mut a, &all[..], 0.0, rule, SharedClock::at_step(0))
            }
        };
        for fast in [true, false] {
            let out = run(&lam, true, fast);
            assert_eq!(out.bad.map(|b| (b.0, b.1)), Some((n - 2, "gradient")), "n = {n}");
            let out = run(&lam, false, fast);
            assert_eq!(out.bad.map(|b| (b.0, b.1)), Some((n - 2, "demand")), "n = {n}");
            let mut big = vec![1e308; n];
            big[0] = 0.5;
            let out = run(&big, true, fast);
            assert!(out.bad.is_none() && out.clamped == n as u64 - 1, "n = {n}");
        }
    }
}

/// Precomputed factors handed over strip by strip.
#[derive(Clone, Copy)]
struct Given<'a>(&'a [f64]);

impl Factors for Given<'_> {
    fn fill(self, lo: usize, xbar: &[f64], out: &mut [f64]) {
        assert_eq!(xbar.len(), out.len());
        out.copy_from_slice(&self.0[lo..lo + out.len()]);
    }
}

/// A chunk's update by [`update_in_strips`] and by one pass (the factors given whole to
/// [`update`]) from the same demands and averages: the same bits of both, of the demands'
/// sum, the same clamped count and error. Returns the strips' result.
fn strips_match_one_pass<H: Heard, A: Param, R: Ratios, C: Clock>(
    (x0, a0): (&[f64], &[f64]),
    (heard, alpha, rule, clock): (H, A, R, C),
    lam: &[f64],
    what: &str,
) -> ChunkOut {
    let n = x0.len();
    let bits = |v: &[f64]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
    let (mut x, mut a) = (x0.to_vec(), a0.to_vec());
    let strips = update_in_strips(&mut x, &mut a, heard, alpha, rule, clock, Given(lam), &mut vec![0.0; n]);
    let (mut y, mut b) = (x0.to_vec(), a0.to_vec());
    let whole = update(&mut y, &mut b, heard, alpha, rule.strip(0, n, lam), clock);
    assert_eq!((bits(&x), bits(&a)), (bits(&y), bits(&b)), "{what}");
    assert_eq!(strips.sum_x.to_bits(), whole.sum_x.to_bits(), "{what}");
    assert_eq!(strips.clamped, whole.clamped, "{what}");
    assert_eq!(strips.bad.map(|b| (b.0, b.1)), whole.bad.map(|b| (b.0, b.1)), "{what}");
    strips
}

/// S-AIMD's draws computed in the loop (`draws::Stream`, what the AVX-512 copy of the
/// decrease takes) give, strip by strip, the bits of the draws filled first: each strip
/// spans the stream at its own first agent. Runs in the tests' copy, so it checks the
/// stream's numbers and offsets on a CPU without AVX-512 too (there
/// `chunk::tests::fused_draws_give_the_filled_bits` compares the filled path with itself).
#[cfg(target_arch = "x86_64")]
#[test]
fn streamed_draws_in_strips_give_the_filled_bits() {
    let draws = crate::engine::draws::Draws::new(11, 3);
    for (n, first) in [(CHUNK, 0), (CHUNK, 3 * CHUNK), (STRIP + 3, 7)] {
        let x0: Vec<f64> = (0..n).map(|i| 0.1 + (i as f64 * 0.37).sin().abs()).collect();
        let a0: Vec<f64> = (0..n).map(|i| 0.5 + (i as f64 * 0.11).cos().abs()).collect();
        let lam: Vec<f64> = (0..n).map(|i| 0.2 + 0.5 * (i as f64 * 0.73).sin().abs()).collect();
        let heard: Vec<bool> = (0..n).map(|i| i % 7 != 2).collect();
        let mut filled = vec![0.0; n];
        draws.fill_uniform(9, 2, first, &mut filled);
        let stream = draws.stream_anywhere(9, 2, first);
        fn rule<U: Param>(uniform: U) -> Stochastic<'static, f64, U> {
            Stochastic {
                lambda: &[],
                gamma: 0.9,
                uniform,
                beta: 0.5,
                check: true,
            }
        }
        let clock = SharedClock::at_step(4);
        for per_agent in [false, true] {
            let (mut x, mut a) = (x0.clone(), a0.clone());
            let (mut y, mut b) = (x0.clone(), a0.clone());
            let mut buf = vec![0.0; n];
            let (g, u) = (Given(&lam), &filled[..]);
            let (s, f) = if per_agent {
                let h = &heard[..];
                (
                    update_in_strips(&mut x, &mut a, h, 0.25, rule(stream), clock, g, &mut buf),
                    update_in_strips(&mut y, &mut b, h, 0.25, rule(u), clock, g, &mut buf),
                )
            } else {
                (
                    update_in_strips(&mut x, &mut a, Everyone, 0.0, rule(stream), clock, g, &mut buf),
                    update_in_strips(&mut y, &mut b, Everyone, 0.0, rule(u), clock, g, &mut buf),
                )
            };
            let what = format!("n = {n}, first = {first}, per-agent bits {per_agent}");
            let differ = (0..n).find(|&i| (x[i].to_bits(), a[i].to_bits()) != (y[i].to_bits(), b[i].to_bits()));
            assert_eq!(differ, None, "{what}: the first agent whose demand or average differs");
            assert_eq!((s.sum_x.to_bits(), s.clamped), (f.sum_x.to_bits(), f.clamped), "{what}");
            // Some agents backed off and some did not: the draws decided.
            let moved = x.iter().zip(&x0).filter(|(new, old)| new < old).count();
            assert!(moved > n / 10 && moved < n, "{what}: {moved} of {n} backed off");
        }
    }
}

/// The strips give the bits of one pass over the chunk for both rules, on per-agent bits
/// (strips) and a perfect channel (strips for a full chunk, blocks below), at lengths
/// around a strip and a chunk; a non-finite factor is found in whichever strip holds the
/// first one, also after a strip whose finite factors' sum overflows.
#[test]
fn strips_give_the_bits_of_one_pass() {
    for n in [1, 7, 13, STRIP - 1, STRIP, STRIP + 1, STRIP + 44, 1000, 2047, CHUNK] {
        let x0: Vec<f64> = (0..n).map(|i| 0.1 + (i as f64 * 0.37).sin().abs()).collect();
        let a0: Vec<f64> = (0..n).map(|i| 0.5 + (i as f64 * 0.11).cos().abs()).collect();
        let u: Vec<f64> = (0..n).map(|i| ((i * 7919) % 1000) as f64 / 1000.0).collect();
        let beta: Vec<f64> = (0..n).map(|i| 0.3 + 0.0002 * i as f64).collect();
        let heard: Vec<bool> = (0..n).map(|i| i % 5 != 1).collect();
        let smooth: Vec<f64> = (0..n).map(|i| (i as f64 * 0.73).sin() * 1.4).collect();
        let mut faulty = smooth.clone();
        if n > STRIP + 2 {
            faulty[..STRIP].fill(1e308);
        }
        if n > 2 {
            faulty[n - 2] = f64::NAN;
            faulty[n / 2] = f64::INFINITY;
        }
        let clock = SharedClock::at_step(3);
        for (lam, is_faulty) in [(&smooth, false), (&faulty, true)] {
            let det = Deterministic {
                lambda: &[],
                gamma: 0.9,
                beta: &beta[..],
                check: true,
            };
            let sto = Stochastic {
                lambda: &[],
                gamma: 0.9,
                uniform: &u[..],
                beta: 0.5,
                check: true,
            };
            let at = |r| format!("n = {n}, run {r}, faulty {is_faulty}");
            let s = (&x0[..], &a0[..]);
            let outs = [
                strips_match_one_pass(s, (Everyone, 0.0, det, clock), lam, &at(0)),
                strips_match_one_pass(s, (&heard[..], 0.25, det, clock), lam, &at(1)),
                strips_match_one_pass(s, (Everyone, 0.0, sto, clock), lam, &at(2)),
                strips_match_one_pass(s, (&heard[..], 0.25, sto, clock), lam, &at(3)),
            ];
            for (r, out) in outs.iter().enumerate() {
                let bad = out.bad.map(|b| (b.0, b.1));
                if !is_faulty {
                    assert!(bad.is_none() && (n < 8 || out.clamped > 0), "{}", at(r));
                } else if n > 2 {
                    assert_eq!(bad, Some(((n / 2).min(n - 2), "gradient")), "{}", at(r));
                }
            }
        }
    }
}

#[test]
fn non_finite_is_located() {
    let mut x = [1.0, f64::INFINITY];
    let mut xb = [1.0, 1.0];
    let out = increase(&mut x, &mut xb, 1.0, SharedClock::at_step(0));
    assert_eq!(out.bad.map(|b| (b.0, b.1)), Some((1, "demand")));
}
