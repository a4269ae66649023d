//! Counting what Zenoh's access control refuses.
//!
//! With the secure profile, Zenoh checks every message against the access
//! list inside its routing, before any rrtqx callback runs, and says so only
//! in a trace-level event of its `access_control` interceptor ("… is
//! unauthorized to put on rrtqx/uav1/vehicle/state"). That event is the one
//! place a refused attempt shows, so this tracing layer listens to that
//! target alone, counts the refusals and reports each of the first ten,
//! then every hundredth, on stderr beside the other logs.

use std::fmt::Write as _;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use tracing::field::{Field, Visit};
use tracing::{Event, Level, Subscriber};
use tracing_subscriber::filter::Targets;
use tracing_subscriber::layer::{Context, Layer};

/// Where Zenoh logs its access-control decisions.
pub const ACCESS_CONTROL_TARGET: &str = "zenoh::net::routing::interceptor::access_control";

/// What a refusal's message says (the granted ones say "is authorized").
const REFUSED: &str = "is unauthorized to";

/// The layer; [`AccessRefusals::count`] reads the running count.
#[derive(Clone, Default)]
pub struct AccessRefusals {
    refused: Arc<AtomicU64>,
}

impl AccessRefusals {
    /// Refusals seen so far.
    pub fn count(&self) -> u64 {
        self.refused.load(Ordering::Relaxed)
    }

    /// The filter the layer goes with: Zenoh's access-control events, at
    /// every level down to trace, and nothing else.
    pub fn filter() -> Targets {
        Targets::new().with_target(ACCESS_CONTROL_TARGET, Level::TRACE)
    }

    /// Count `message` when it is a refusal; returns the count then.
    fn note(&self, message: &str) -> Option<u64> {
        message.contains(REFUSED).then(|| self.refused.fetch_add(1, Ordering::Relaxed) + 1)
    }
}

/// Collects an event's `message` field.
#[derive(Default)]
struct Message(String);

impl Visit for Message {
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            let _ = write!(self.0, "{value:?}");
        }
    }
}

impl<S: Subscriber> Layer<S> for AccessRefusals {
    fn on_event(&self, event: &Event<'_>, _ctx: Context<'_, S>) {
        let mut m = Message::default();
        event.record(&mut m);
        if let Some(n) = self.note(&m.0) {
            if n <= 10 || n % 100 == 0 {
                // Not a tracing event: one emitted from inside a layer's
                // callback is dropped by the dispatcher.
                eprintln!("rrtqx-air: access control refused an attempt ({n} so far): {}", m.0);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tracing_subscriber::layer::SubscriberExt;

    #[test]
    fn counts_refusals_on_zenohs_target_only() {
        let layer = AccessRefusals::default();
        let subscriber = tracing_subscriber::registry()
            .with(layer.clone().with_filter(AccessRefusals::filter()));
        tracing::subscriber::with_default(subscriber, || {
            let key = "rrtqx/uav1/vehicle/state";
            tracing::trace!(target: ACCESS_CONTROL_TARGET, "ab12 on lo is unauthorized to put on {key}");
            tracing::trace!(target: ACCESS_CONTROL_TARGET, "ab12 on lo is authorized to put on {key}");
            tracing::trace!(
                target: ACCESS_CONTROL_TARGET,
                "Using cached result: ab12 is unauthorized to query on rrtqx/uav1/nav"
            );
            // The same words elsewhere are not Zenoh's refusals.
            tracing::warn!("someone is unauthorized to do this");
        });
        assert_eq!(layer.count(), 2);
    }
}
