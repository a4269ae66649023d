//! A lossy link, for tests only: what a session receives on its
//! subscriptions is dropped, duplicated and delayed by a random latency (so
//! reordered) before the callback sees it. `--link-faults
//! drop=0.2,jitter_ms=50` on every process flies a vehicle over a bad
//! Wi-Fi link on loopback. Queries and replies are not touched (an operator
//! request is retried by the operator).
//!
//! Delivery: one thread per session holds the delayed messages in a
//! deadline heap and runs each callback at its time.

use rand::{RngExt, SeedableRng};
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::sync::mpsc::{self, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// What goes wrong, per received message.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LinkFaults {
    /// Probability a message is lost.
    pub drop: f64,
    /// Probability a delivered message is delivered twice.
    pub duplicate: f64,
    /// Every message is delayed by `delay_ms` + U(0, `jitter_ms`).
    pub delay_ms: f64,
    pub jitter_ms: f64,
    /// Seed of the fault draws.
    pub seed: u64,
}

#[derive(Debug, thiserror::Error)]
#[error("--link-faults '{spec}': {reason} (e.g. drop=0.2,jitter_ms=50,duplicate=0.01,delay_ms=5,seed=1)")]
pub struct BadLinkFaults {
    spec: String,
    reason: String,
}

impl std::str::FromStr for LinkFaults {
    type Err = BadLinkFaults;
    fn from_str(spec: &str) -> Result<Self, Self::Err> {
        let bad = |reason: String| BadLinkFaults { spec: spec.to_string(), reason };
        let mut f = LinkFaults::default();
        for part in spec.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (key, value) =
                part.split_once('=').ok_or_else(|| bad(format!("'{part}' is not key=value")))?;
            let number: f64 =
                value.parse().map_err(|_| bad(format!("{key}: '{value}' is not a number")))?;
            let probability = |v: f64| {
                if (0.0..=1.0).contains(&v) {
                    Ok(v)
                } else {
                    Err(bad(format!("{key} must be in [0, 1], got {v}")))
                }
            };
            let millis = |v: f64| {
                if v.is_finite() && (0.0..=10_000.0).contains(&v) {
                    Ok(v)
                } else {
                    Err(bad(format!("{key} must be in [0, 10000] ms, got {v}")))
                }
            };
            match key {
                "drop" => f.drop = probability(number)?,
                "duplicate" => f.duplicate = probability(number)?,
                "delay_ms" => f.delay_ms = millis(number)?,
                "jitter_ms" => f.jitter_ms = millis(number)?,
                "seed" if number >= 0.0 && number.fract() == 0.0 => f.seed = number as u64,
                "seed" => return Err(bad(format!("seed must be a whole number, got {value}"))),
                other => {
                    return Err(bad(format!(
                        "unknown key '{other}' (drop, duplicate, delay_ms, jitter_ms, seed)"
                    )))
                }
            }
        }
        Ok(f)
    }
}

type Delivery = Box<dyn FnOnce() + Send>;

/// Where a payload goes once it survived the faults.
pub type Sink = Arc<dyn Fn(&[u8]) + Send + Sync>;

struct Delayed {
    due: Instant,
    order: u64,
    run: Delivery,
}

impl PartialEq for Delayed {
    fn eq(&self, other: &Self) -> bool {
        (self.due, self.order) == (other.due, other.order)
    }
}
impl Eq for Delayed {}
impl PartialOrd for Delayed {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Delayed {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        (self.due, self.order).cmp(&(other.due, other.order))
    }
}

/// The faults of one session: decides each message's fate and delivers it.
pub struct FaultyDelivery {
    faults: LinkFaults,
    rng: Mutex<rand_chacha::ChaCha8Rng>,
    to_thread: Mutex<Sender<(Duration, Delivery)>>,
}

impl FaultyDelivery {
    pub fn start(faults: LinkFaults) -> Arc<FaultyDelivery> {
        let (tx, rx) = mpsc::channel::<(Duration, Delivery)>();
        std::thread::Builder::new()
            .name("link-faults".into())
            .spawn(move || {
                let mut heap: BinaryHeap<Reverse<Delayed>> = BinaryHeap::new();
                let mut order = 0u64;
                loop {
                    let now = Instant::now();
                    while heap.peek().is_some_and(|Reverse(d)| d.due <= now) {
                        let Some(Reverse(d)) = heap.pop() else { break };
                        (d.run)();
                    }
                    let wait = heap.peek().map_or(Duration::from_secs(1), |Reverse(d)| {
                        d.due.saturating_duration_since(now)
                    });
                    match rx.recv_timeout(wait) {
                        Ok((delay, run)) => {
                            order += 1;
                            heap.push(Reverse(Delayed { due: Instant::now() + delay, order, run }));
                        }
                        Err(RecvTimeoutError::Timeout) => {}
                        Err(RecvTimeoutError::Disconnected) => return,
                    }
                }
            })
            .expect("spawning the link-faults thread");
        Arc::new(FaultyDelivery {
            faults,
            rng: Mutex::new(rand_chacha::ChaCha8Rng::seed_from_u64(faults.seed)),
            to_thread: Mutex::new(tx),
        })
    }

    /// Deliver `payload` to `deliver` as the faults say: not at all, once
    /// or twice, each after its own delay.
    pub fn deliver(&self, payload: Vec<u8>, deliver: Sink) {
        let f = &self.faults;
        let (copies, delays) = {
            let mut rng = self.rng.lock().unwrap_or_else(|p| p.into_inner());
            if rng.random::<f64>() < f.drop {
                return;
            }
            let copies = if rng.random::<f64>() < f.duplicate { 2 } else { 1 };
            let mut delay = || f.delay_ms + f.jitter_ms * rng.random::<f64>();
            (copies, [delay(), delay()])
        };
        let payload = Arc::new(payload);
        let tx = self.to_thread.lock().unwrap_or_else(|p| p.into_inner());
        for delay_ms in &delays[..copies] {
            let (p, d) = (payload.clone(), deliver.clone());
            let _ = tx.send((Duration::from_secs_f64(delay_ms / 1000.0), Box::new(move || d(&p))));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn the_spec_parses_and_bad_ones_name_the_key() {
        let f: LinkFaults = "drop=0.2, jitter_ms=50,duplicate=0.01,seed=3".parse().unwrap();
        assert_eq!(
            f,
            LinkFaults { drop: 0.2, duplicate: 0.01, delay_ms: 0.0, jitter_ms: 50.0, seed: 3 }
        );
        for (bad, says) in [
            ("drop=2", "drop must be in"),
            ("loss=0.1", "unknown key 'loss'"),
            ("jitter_ms", "not key=value"),
            ("delay_ms=-1", "delay_ms"),
        ] {
            let e = bad.parse::<LinkFaults>().unwrap_err().to_string();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }

    #[test]
    fn about_the_asked_share_is_lost_duplicated_and_late_and_the_rest_arrives() {
        let faults =
            LinkFaults { drop: 0.2, duplicate: 0.1, jitter_ms: 20.0, ..Default::default() };
        let d = FaultyDelivery::start(faults);
        let got = Arc::new(AtomicUsize::new(0));
        let order = Arc::new(Mutex::new(Vec::new()));
        let (g, o) = (got.clone(), order.clone());
        let sink: Sink = Arc::new(move |p: &[u8]| {
            g.fetch_add(1, Ordering::SeqCst);
            o.lock().unwrap().push(p[0]);
        });
        for i in 0..2000u32 {
            d.deliver(vec![(i % 251) as u8], sink.clone());
        }
        std::thread::sleep(Duration::from_millis(200));
        let n = got.load(Ordering::SeqCst) as f64;
        // 2000 × 0.8 × 1.1 = 1760 expected.
        assert!((1660.0..1860.0).contains(&n), "{n} delivered");
        let order = order.lock().unwrap();
        assert!(order.windows(2).any(|w| w[1] < w[0] && w[0] - w[1] < 100), "never reordered");
    }
}
