//! Who may say what: the access-control list of the secure profile, as
//! Zenoh's own `access_control` configuration (no rrtqx-made checks).
//!
//! Every process enforces the same list on what reaches it (ingress): a
//! remote is known by its certificate's common name (TLS with mutual
//! authentication) or by its user name (user/password authentication), and
//! its role decides what it may publish, ask, answer and declare alive:
//!
//! | role | may publish | may ask | may answer | liveliness |
//! |---|---|---|---|---|
//! | ground | `map/edit`, `pace` | `nav`, `map/state`, `tree` | — | `alive/ground` |
//! | air | set-points, `vehicle/command`, telemetry, `vehicle/state` (MAVLink relay) | — | `nav`, `map/state`, `tree` | `alive/air` |
//! | sim | `vehicle/state`, `map/tracked` | — | — | `alive/sim` |
//!
//! The three roles may subscribe to anything under `rrtqx/`, and each
//! process sends anything to them (egress). Anyone else matches no subject
//! and gets the default, deny: it can neither command nor read.
//!
//! With user/password, Zenoh knows the user only on the side that accepted
//! the connection (the listener checks the connecting peer's password; the
//! peer that connected learns no name: zenoh#2578). Air connects to the
//! sim, so on air the sim has no name. The list then names ground alone
//! (it always connects in) and gives air's and sim's rights to any peer
//! that authenticated: a stranger without a password cannot connect and a
//! sim or air cannot command, but a holder of the air or sim password could
//! publish states. Only TLS names both ends of every link.

use crate::keys::Role;
use serde_json::{json, Value};

/// How a remote peer is named in the list.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Identity {
    /// TLS: the common name of the peer's certificate is its role.
    CertCommonName,
    /// user/password: the user name is its role.
    Username,
}

/// Ingress message kinds a role may send, with the key suffixes (under
/// `rrtqx/<any vehicle>/`) it may send them on.
fn writes(role: Role) -> Vec<(&'static str, Vec<&'static str>)> {
    match role {
        Role::Ground => vec![
            ("put", vec!["map/edit", "pace"]),
            ("query", vec!["nav", "map/state", "tree"]),
            ("liveliness_token", vec!["alive/ground"]),
        ],
        Role::Air => vec![
            (
                "put",
                vec![
                    "vehicle/setpoint",
                    "vehicle/command",
                    // A MAVLink vehicle's states, relayed for the ground.
                    "vehicle/state",
                    "status",
                    "plan",
                    "tree",
                    "learning",
                    "learning/weights",
                    "map/state",
                ],
            ),
            ("declare_queryable", vec!["nav", "map/state", "tree"]),
            ("reply", vec!["nav", "map/state", "tree"]),
            ("liveliness_token", vec!["alive/air"]),
        ],
        Role::Sim => vec![
            ("put", vec!["vehicle/state", "map/tracked"]),
            ("liveliness_token", vec!["alive/sim"]),
        ],
    }
}

const ROLES: [Role; 3] = [Role::Ground, Role::Air, Role::Sim];

/// Every Zenoh ACL message kind.
const ALL_MESSAGES: [&str; 9] = [
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
];

/// The `access_control` section of a Zenoh configuration.
pub fn access_control(by: Identity) -> Value {
    let mut rules = vec![
        json!({
            "id": "read",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"],
            "key_exprs": ["rrtqx/**"],
        }),
        json!({
            "id": "send",
            "permission": "allow",
            "flows": ["egress"],
            "messages": ALL_MESSAGES,
            "key_exprs": ["rrtqx/**"],
        }),
    ];
    // Who is named how. With user/password only ground is named (it always
    // connects in); air and sim stand for "a peer that authenticated".
    let (subjects, names): (Vec<Value>, [&str; 3]) = match by {
        Identity::CertCommonName => (
            ROLES
                .iter()
                .map(|r| json!({ "id": r.as_str(), "cert_common_names": [r.as_str()] }))
                .collect(),
            ["ground", "air", "sim"],
        ),
        Identity::Username => (
            vec![json!({ "id": "ground", "usernames": ["ground"] }), json!({ "id": "peer" })],
            ["ground", "peer", "peer"],
        ),
    };
    let mut everyone: Vec<&str> = names.to_vec();
    everyone.dedup();
    let mut policies = vec![json!({ "rules": ["read", "send"], "subjects": everyone })];
    for (role, subject) in ROLES.into_iter().zip(names) {
        let name = role.as_str();
        let mut ids = Vec::new();
        for (message, suffixes) in writes(role) {
            let id = format!("{name}-{message}");
            let keys: Vec<String> = suffixes.iter().map(|s| format!("rrtqx/*/{s}")).collect();
            rules.push(json!({
                "id": id,
                "permission": "allow",
                "flows": ["ingress"],
                "messages": [message],
                "key_exprs": keys,
            }));
            ids.push(id);
        }
        policies.push(json!({ "rules": ids, "subjects": [subject] }));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// Whether a role may put on a key suffix (e.g. `"vehicle/state"`), as the
/// list says; for tests and for the docs.
pub fn may_put(role: Role, suffix: &str) -> bool {
    writes(role).iter().any(|(m, keys)| *m == "put" && keys.contains(&suffix))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zenoh_accepts_the_list() {
        for by in [Identity::CertCommonName, Identity::Username] {
            let mut c = zenoh::Config::default();
            c.insert_json5("access_control", &access_control(by).to_string()).unwrap();
            assert_eq!(c.get_json("access_control/default_permission").unwrap(), "\"deny\"");
        }
    }

    #[test]
    fn only_the_sim_and_the_relay_publish_states_and_only_ground_edits_the_map() {
        assert!(may_put(Role::Sim, "vehicle/state"));
        assert!(!may_put(Role::Ground, "vehicle/state"));
        assert!(may_put(Role::Ground, "map/edit"));
        assert!(!may_put(Role::Air, "map/edit"));
        assert!(!may_put(Role::Sim, "map/edit"));
        assert!(!may_put(Role::Ground, "vehicle/setpoint"));
        assert!(!may_put(Role::Sim, "vehicle/command"));
        assert!(may_put(Role::Air, "vehicle/command"));
    }

    #[test]
    fn each_role_declares_only_its_own_token() {
        for role in ROLES {
            for other in ROLES {
                let token = format!("alive/{}", other.as_str());
                let may = writes(role)
                    .iter()
                    .any(|(m, keys)| *m == "liveliness_token" && keys.contains(&token.as_str()));
                assert_eq!(may, role == other, "{role:?} declaring {token}");
            }
        }
    }
}
